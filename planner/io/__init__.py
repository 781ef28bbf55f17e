"""Layer 2, input and output: bounded text reading, atomic writes, the workspace-set XML, cell
TOML files, MC-Basic text. Reads and writes; decides nothing about the spec's rules (that is
``planner.rules``)."""
