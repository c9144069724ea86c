"""The run: `mapp` (cli) and `mapp-coordinator` (cluster), the pipeline, the agent and
tracker pools, the transports and the outputs."""
import common  # noqa: F401  (before numpy: see common/blas.py)
