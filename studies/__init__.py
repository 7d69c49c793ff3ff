"""Simulated robots and scenarios, noise models, studies, figures, the ``axbycz`` command line."""
