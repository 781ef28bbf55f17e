"""The session-2 reader and replay of MC-Basic, kept verbatim as the reference of the faster ones.

``parser.py`` + ``mcbasic.lark``: the whole-program LALR parse (lark building the statements
of the complete text); ``checker.py``: the tree-walking replay. tests/io/test_mcbasic_equivalence.py
and tests/rules/test_checker_equivalence.py compare planner.io.mcbasic and planner.rules.checker
with them (statements, errors, verdicts). Not used by planner/.
"""
