"""Robots and sensors: the device interfaces, their drivers and fakes, and the backend registry.

Importing the package registers the built-in backends (:mod:`app.devices.builtin_backends`) in
:mod:`app.devices.registry`.
"""

from app.devices import builtin_backends as _builtin_backends  # noqa: F401  (registers them)
