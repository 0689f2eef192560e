"""The controllers: JIS-MPC (the paper's QP, its blocks, feasibility, solvers) and the IS-MPC baseline."""
