"""Contact models [docs/model.md §3, 4]: chosen once from the scene by ``contact.rule``.

* ``split`` (default): :class:`~solver.contacts.split.SplitImpulses`, predictive
  detection, impulsive and load-bearing phases solved by sequential impulses;
* ``paper``: :class:`~solver.contacts.paper.PaperImpulses`, the paper's rule literally;
* ``contact.model = "soft"``: :class:`~solver.contacts.soft.SoftContacts`, regularised
  spheres stepped in sub-steps by the ``respa`` integrator (docs/model.md §10).

Every model offers the calls of :class:`~solver.contacts.base.ContactModel`; a scene
without contacts (no ``[contact]`` table, or neither kind on) gets ``None``.
"""

from __future__ import annotations

from ..scene import Scene
from ..state import State
from .base import ContactImpulses, ContactModel
from .paper import PaperImpulses
from .soft import SoftContacts
from .split import SplitImpulses

MODELS = {"split": SplitImpulses, "paper": PaperImpulses}


def make_contact_model(scene: Scene, state: State) -> ContactModel | None:
    """The scene's contact model, or None when it has no contacts switched on."""
    c = scene.contact
    if c is None or not (c.particles or (scene.wall is not None and c.wall)):
        return None
    if c.model == "soft":
        return SoftContacts(scene, state)
    return MODELS[c.rule](scene, state)


__all__ = ["MODELS", "ContactImpulses", "ContactModel", "make_contact_model"]
