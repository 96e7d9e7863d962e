"""Servo simulation: a plant per axis (:mod:`.plant`), a controller for all axes (:mod:`.controllers`),
and the loop that runs them together (:mod:`.loop`: ``simulate``).

This package imports none of them: the config validates ``controller.type`` against
:data:`.controllers.REGISTRY` and the loop imports the config, so importing the registry must not
import the loop.
"""
