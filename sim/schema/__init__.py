"""The bottom of the project: what every layer shares.

The configuration base with file:line errors (`configfile`), the rig bus file (`bus`), the run
file's format (`runfile`), the EtherCAT state names (`ethercat`), the end of a child
process with its parent (`lifetime`) and where parallel tasks run (`executor`: local processes or
a Dask cluster). `rig` (the master, the
recorder), `analysis` (the reader) and `sim` (the emulator, the plant, the model) import it; it
imports nothing else of `rig`, `analysis` or `sim` (a test walks the imports). It sits inside
`sim` because the project's top-level packages are fixed (`rig`, `analysis`, `sim`) and `sim` is
the lowest of them: see docs/architecture.md.
"""
