"""Fault-injection campaigns (issue 15): a campaign file names base plans, axes that set plan values by their path,
and a design (grid, Latin hypercube) that picks the points; every point of every plan is one run of the pure
`run_plan`, on Dask workers, and lands as one row of a resumable parquet store."""
