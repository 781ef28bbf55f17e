"""Layer 3, the controller's rules: set validation (2xx), exact straight-move legality (rule 13),
the controller emulation with its ``WSPC_*`` functions, and the MC-Basic program checker."""
