"""The polynomial NARX core: terms, models, their lowered form, identification and refinement.

==================  ==========================================================================
``terms``           regressors (signals, factors, terms) and their text/LaTeX rendering
``model``           :class:`~hystnarx.narx.model.PolynomialNARX`: simulation, printing, files
``lowered``         the lowered form every compiled kernel reads (signal layout, term table)
``identification``  FROLS / least-squares identification (:func:`identify`)
``refine``          free-run refinement and pruning of identified models
``metrics``         error measures (RMSE, NRMSE)
``interop``         conversion from and to SysIdentPy models
==================  ==========================================================================

Submodules are imported on first use (``import hystnarx`` stays fast).
"""
