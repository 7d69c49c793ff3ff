"""Published closed-form initializers for AXB = YCZ and hand-eye solvers for the Z0 step.

Each initializer has the signature ``(data, **options) -> relax.Estimate`` and is
published to :mod:`relax.registry` as an :class:`relax.registry.Initializer` (with its declared
requirements) through the ``axbycz.initializers`` entry points in ``pyproject.toml``.
"""
