"""Control laws behind one small interface (see :mod:`controllers.base`)."""

from plantlab.controllers.base import Controller, ControllerError
from plantlab.controllers.registry import controller_names, make_controller

__all__ = ["Controller", "ControllerError", "controller_names", "make_controller"]
