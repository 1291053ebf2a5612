"""`imd noise`: synthetic noise for experiments."""

from __future__ import annotations

from pathlib import Path

import typer

from ._common import UserError, check_output_path, choice, user_errors

KINDS = ("gaussian", "impulsive", "tangential")


def noise_command(
    inp: Path = typer.Argument(..., metavar="IN", help="Clean mesh (OBJ, PLY, STL or OFF)."),
    out: Path = typer.Option(..., "-o", "--output", help="Noisy mesh (same connectivity)."),
    b: str = typer.Option(None, "--noise", "-b", metavar="<b|low|medium|high>",
                          help="Noise level b: σ = b · mean edge length; or low|medium|high.  [default: 0.2]"),
    b_old: str = typer.Option(None, "--b", hidden=True, help="The former name of --noise."),
    kind: str = typer.Option("gaussian", "--kind", **choice("--kind", KINDS),
                             help="gaussian (along the normals), impulsive or tangential."),
    fraction: float = typer.Option(0.1, "--fraction", help="Share of vertices moved (impulsive noise)."),
    seed: int = typer.Option(0, "--seed"),
) -> None:
    """Add synthetic noise to a mesh (the paper's protocol: Gaussian along the vertex normals)."""
    with user_errors():
        import sphparam
        from imdnet.noise import NOISE_LEVELS, gaussian_normal_noise, impulsive_noise, tangential_noise
        from sphparam.io import MESH_SUFFIXES, load_mesh, save_mesh

        if b is not None and b_old is not None:
            raise UserError("--noise and --b (its former name) are the same option: give one")
        b = next((x for x in (b, b_old) if x is not None), "0.2")
        level = NOISE_LEVELS.get(b)
        if level is None:
            try:
                level = float(b)
            except ValueError:
                raise UserError(f"--noise must be a number or one of {', '.join(NOISE_LEVELS)}, got {b!r}") from None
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
