"""Infrastructure every layer may use and that uses no other part of modelgen.

| module | what |
|---|---|
| ``executor`` | one interface for spreading independent tasks: in-process, local processes, Dask |
| ``progress`` | stage timing and progress (a bar on a terminal, log lines otherwise) |
| ``atomic`` | atomic output files and staged output folders |
"""
