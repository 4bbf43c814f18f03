"""The solve: constraints compiled to rows, the prefactored exact saddle solve, a reference KKT."""
