"""Ground-truth evaluation of the warping methods (``rephoto evaluate DATADIR``).

Modules: :mod:`.data` (pairs with a known homography), :mod:`.scene` (synthetic parallax
scenes), :mod:`.lines` (line selection and noise), :mod:`.cases` (what is measured),
:mod:`.softsolve` (soft constraints and AAAP-H on the engine's factorisation),
:mod:`.methods` (the methods behind the registry's call shape), :mod:`.run` (the command).
"""
