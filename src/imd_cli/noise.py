"""`imd noise`: synthetic noise for experiments."""

from __future__ import annotations

from pathlib import Path

import typer

from ._common import check_output_path, user_errors


def noise_command(
    inp: Path = typer.Argument(..., metavar="IN", help="Clean mesh (OBJ, PLY, STL or OFF)."),
    out: Path = typer.Option(..., "-o", "--output", help="Noisy mesh (same connectivity)."),
    b: str = typer.Option("0.2", "--b", help="Noise level: σ = b · mean edge length; or low|medium|high."),
    kind: str = typer.Option("gaussian", "--kind", help="gaussian (along normals)|impulsive|tangential."),
    fraction: float = typer.Option(0.1, "--fraction", help="Share of vertices moved (impulsive noise)."),
    seed: int = typer.Option(0, "--seed"),
) -> None:
    """Add synthetic noise to a mesh (the paper's protocol: Gaussian along the vertex normals)."""
    with user_errors():
        import sphparam
        from imdnet.noise import NOISE_LEVELS, gaussian_normal_noise, impulsive_noise, tangential_noise
        from sphparam.io import MESH_SUFFIXES, load_mesh, save_mesh

        if kind not in ("gaussian", "impulsive", "tangential"):
            raise ValueError(f"--kind must be gaussian, impulsive or tangential, got {kind!r}")
        level = NOISE_LEVELS.get(b)
        if level is None:
            try:
                level = float(b)
            except ValueError:
                raise ValueError(f"--b must be a number or one of {', '.join(NOISE_LEVELS)}, got {b!r}") from None
        check_output_path(inp, out, MESH_SUFFIXES)
        V, F = load_mesh(inp)
        sphparam.check_mesh(*sphparam.validate_mesh(V, F, orient=True)[:2])  # clear errors for bad meshes
        if kind == "gaussian":
            noisy = gaussian_normal_noise(V, F, level, seed)
        elif kind == "impulsive":
            noisy = impulsive_noise(V, F, fraction, level, seed)
        else:
            noisy = tangential_noise(V, F, level, seed)
        save_mesh(out, noisy, F)
    typer.echo(f"{kind} noise b={level:g} on {len(V)} vertices → {out}")
