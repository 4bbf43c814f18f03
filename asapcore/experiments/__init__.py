"""The paper's experiments rebuilt as figures and a table (``rephoto experiments OUTDIR``)."""
