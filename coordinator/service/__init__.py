"""`mapp serve` and its clients: a long-running planning service with a warm pool of agents, a
job queue and a store that survives restarts (docs/formats.md, docs/protocol.md)."""
