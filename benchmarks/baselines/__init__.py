"""Independent SymPy baselines of the "bare" 12-DoF parachute-riser-payload system.

These modules derive the system (gravity + linear riser spring-damper, constant
masses) directly with ``sympy.physics.mechanics.KanesMethod``, as a SymPy user
would, without reference to ``prps`` or ``codegen``.  They exist to

* cross-check ``prps`` (an independent derivation of the same equations), and
* give reference speeds for the "usual" (lambdify + numpy.linalg.solve) and the
  PyDy/Cython ways of evaluating the equations of motion.

Modules
-------
model        the symbolic model (``build_kane()``), ``PARAM_NAMES``, state names
usual        ``make_usual()`` -> ``rhs_udot(q, u, params)`` via lambdify(cse=True)
pydy_cython  ``make_pydy()`` -> ``rhs_udot(q, u, params)`` via PyDy's Cython generator
timing       ``time_rhs(fn, q, u, params, seconds)`` -> evaluations per second
"""
