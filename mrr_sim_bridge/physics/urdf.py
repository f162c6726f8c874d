"""URDF of the chain's links, from which pybullet computes the link part of eq. (6).

M_link(q) and bias = C(q, q_dot) q_dot + g(q) of the motor/link equation (6) come from a body
built from this text (see :mod:`.client`): rods along x, continuous joints about z, the tip
payload as a point mass on a fixed link. Rotors are not in it: their constant inertia M_rot
(eqs 6-7) is added by :func:`.chain_model.rotor_inertia`.
"""
from __future__ import annotations

from collections.abc import Sequence

from .hardware import ModuleHardware

__all__ = ["build_urdf", "joint_name"]

_SMALL_INERTIA = 1e-6  # kg·m², link inertia about its long (x) axis
_ROD_RADIUS = 0.02     # m, radius of a link's visual cylinder (display only)


def joint_name(k: int) -> str:
    """URDF name of the joint of module ``k`` (0 = at the base): what /joint_states uses."""
    return f"joint{k}"


def _visual(length: float) -> str:
    """A cylinder along the link's x axis, for RViz (pybullet never sees it)."""
    return (f'<visual><origin xyz="{_fmt(length / 2.0)} 0 0" rpy="0 1.5707963267948966 0"/>'
            f'<geometry><cylinder radius="{_fmt(_ROD_RADIUS)}" length="{_fmt(length)}"/>'
            '</geometry></visual>')


def _fmt(x: float) -> str:
    return repr(float(x))


def build_urdf(hardware: Sequence[ModuleHardware], payload_mass: float = 0.0, *,
               visual: bool = False) -> str:
    """URDF of the chain: rods along x, continuous joints about z, payload point mass at the tip.

    Link inertia: izz as given; iyy = izz (a rod along x) and a small ixx, which keeps the
    tensor physical (pybullet zeroes tensors that violate the triangle inequality).
    ``visual``: add a cylinder per link for RViz (``/robot_description``); the physics loads
    the text without them.
    """
    parts = ['<?xml version="1.0"?>', '<robot name="mrr_chain">',
             '<link name="base"><inertial><mass value="1.0"/>'
             '<inertia ixx="1.0" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="1.0"/>'
             '</inertial></link>']
    parent, offset = "base", 0.0
    for k, module in enumerate(hardware):
        link = module.link
        izz = _fmt(link.inertia)
        shape = _visual(float(link.length)) if visual else ""
        parts.append(
            f'<link name="link{k}">{shape}'
            f'<inertial><origin xyz="{_fmt(link.com)} 0 0" rpy="0 0 0"/>'
            f'<mass value="{_fmt(link.mass)}"/><inertia ixx="{_fmt(_SMALL_INERTIA)}" ixy="0" '
            f'ixz="0" iyy="{izz}" iyz="0" izz="{izz}"/></inertial></link>')
        parts.append(
            f'<joint name="{joint_name(k)}" type="continuous"><parent link="{parent}"/>'
            f'<child link="link{k}"/><origin xyz="{_fmt(offset)} 0 0" rpy="0 0 0"/>'
            '<axis xyz="0 0 1"/><dynamics damping="0" friction="0"/></joint>')
        parent, offset = f"link{k}", float(link.length)
    parts.append(
        f'<link name="payload"><inertial><origin xyz="0 0 0" rpy="0 0 0"/>'
        f'<mass value="{_fmt(payload_mass)}"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>')
    parts.append(
        f'<joint name="payload_joint" type="fixed"><parent link="{parent}"/>'
        f'<child link="payload"/><origin xyz="{_fmt(offset)} 0 0" rpy="0 0 0"/></joint>')
    parts.append("</robot>")
    return "\n".join(parts)
