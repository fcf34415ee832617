"""The locked wire systems as discrete state-space models, shared by fit, observer and MPC.

``locked``
    The state-space models of the locked systems (:class:`~sma_opt.statespace.locked.LockedModel`
    and its family, :func:`~sma_opt.statespace.locked.model_class`).
``radau``
    Their Radau IIA collocation: the equations of one interval and the outputs
    (:class:`~sma_opt.statespace.radau.RadauProblem`).
``step``
    The one step implementation: a compiled damped Newton solve of an interval with exact
    sensitivities (:class:`~sma_opt.statespace.step.StepKernel`), and :func:`~sma_opt.statespace.step.integrate`.

This package imports nothing of :mod:`sma_opt.identify`, :mod:`sma_opt.sensing` or :mod:`mpc`.
"""
