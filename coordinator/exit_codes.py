"""The exit codes of `mapp` commands (docs/formats.md, "Exit codes")."""
EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_INFEASIBLE = 0, 1, 2, 3
EXIT_EXECUTION = 4   # tracked, and the execution failed: body overlap, outside a tube, fault stop
