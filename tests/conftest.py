import os

# Tests see the same float64 / cache set-up as users; keep XLA to one thread so
# parallel test processes on small machines do not oversubscribe the cores.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
