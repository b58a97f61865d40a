"""The CLI verbs, one click module each: parse the options, call one library function, print.

:data:`harness.cli.COMMANDS` lists them; each is imported only when its verb runs.
"""

__all__: list[str] = []
