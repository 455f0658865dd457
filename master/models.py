"""The one factory from a wing configuration to the physics cores.

Every path that turns a :class:`~master.config.Config` into a mesh, a shell model, a
vortex lattice or their interface goes through here: the command line, the FMU builder
(which writes the same arguments into the FMUs' build files), the static aeroelastic
solution and the linearised flutter analysis. The coupled time simulation itself never
imports the cores: it talks to the FMUs only.
"""

from __future__ import annotations

from master.config import START_U_INF, Config


def mesh_arguments(config: Config) -> dict:
    """Keyword arguments of ``delta_wing_mesh`` for the configured wing."""
    w = config.wing
    return {"root_chord": w.root_chord, "span": w.span,
            "n_chord_elements": config.structure.n_chord_elements,
            "clamp_start": w.clamp_start, "clamp_end": w.clamp_end}


def shell_mesh(config: Config):
    """The structural mesh of the configured wing (:class:`fmus.shell_structure.Mesh`)."""
    from fmus.shell_structure import delta_wing_mesh
    return delta_wing_mesh(**mesh_arguments(config))


def shell_model(config: Config, root_bc: str | None = None, theory: str | None = None):
    """(mesh, model) of the configured wing; ``root_bc``/``theory`` override the config."""
    from fmus.shell_structure import delta_wing_model

    m, s = config.material, config.structure
    return delta_wing_model(**mesh_arguments(config), thickness=m.thickness, E=m.E,
                            nu=m.nu, rho=m.rho, theory=theory or s.theory, beta=s.beta,
                            root_bc=root_bc or s.root_bc, k_translation=s.k_translation,
                            k_rotation=s.k_rotation, rho_infinity=s.rho_infinity,
                            amplitude_decay=s.amplitude_decay)


def shell_parameters(config: Config) -> dict:
    """Start values of the shell FMU's parameters (contract names) for the config."""
    m, s = config.material, config.structure
    return {"E": m.E, "nu": m.nu, "rho": m.rho, "thickness": m.thickness, "beta": s.beta,
            "k_translation": s.k_translation, "k_rotation": s.k_rotation,
            "max_substep": s.max_substep, "newton_tol": s.newton_tol,
            "rho_infinity": s.rho_infinity, "amplitude_decay": s.amplitude_decay,
            "guard_rotation_step": s.guard_rotation_step,
            "guard_inplane_ratio": s.guard_inplane_ratio, "theory": s.theory, "root_bc": s.root_bc}


def lattice_arguments(config: Config) -> dict:
    """Keyword arguments of ``VortexLattice.delta_wing`` for the configured wing."""
    w, a = config.wing, config.aero
    return {"root_chord": w.root_chord, "span": w.span, "n_chord": a.n_chord,
            "n_span": a.n_span, "wake_chords": a.wake_chords}


def aero_parameters(config: Config) -> dict:
    """Start values of the aero FMU's parameters and of its ``U_inf`` input."""
    a = config.aero
    return {"rho_air": a.rho_air, "alpha_deg": a.alpha_deg, "wake_chords": a.wake_chords,
            "U_inf": START_U_INF}


def vortex_lattice(config: Config):
    """The configured :class:`fmus.vlm_aero.VortexLattice` (A_b assembled and factored)."""
    from fmus.vlm_aero import VortexLattice

    return VortexLattice.delta_wing(**lattice_arguments(config))


def interface(vl, mesh):
    """The motion/pressure transfer between the shell mesh and the lattice ``vl``: the
    one the aero FMU builds for the default interface nodes (the shell's own elements
    make the pressure transfer conserve force on the shell's tributary areas)."""
    import numpy as np

    return interface_for_nodes(vl, np.asarray(mesh.nodes, float)[:, :2],
                               np.asarray(mesh.elements, int))


def interface_for_nodes(vl, nodes_xy, elements=None):
    """The transfer between any interface node cloud ``nodes_xy`` (n, 2) m, with the
    structure's ``elements`` (m, 4) if known, and the lattice ``vl``: exactly what the aero
    FMU builds when it initialises, so the builder can refuse at build time what the FMU
    would refuse (nodes far outside the planform, a lattice too coarse to transfer on)."""
    from fmus.vlm_aero import Interface

    return Interface.for_lattice(vl, nodes_xy, elements=elements)
