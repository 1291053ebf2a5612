"""`imd warmup`: compile the geometry kernels now, once per install, instead of during the first `imd denoise`."""

from __future__ import annotations

import typer

from ._common import user_errors


def warmup_command(
    force: bool = typer.Option(False, "--force", help="Run the warm-up even if the kernels are compiled."),
) -> None:
    """Compile the numba kernels of `imd denoise` (about 30 s on 2 cores) into numba's cache.

    Denoises a small generated mesh with the shipped model; later commands load the compiled kernels (numba
    keeps them next to the installed packages, or under NUMBA_CACHE_DIR). Nothing is written but that cache.
    """
    import time

    from rich.console import Console
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    from ._kernels import DENOISE_STAGES, cold_stages, compile_notice

    console = Console(stderr=True)
    stages = DENOISE_STAGES["guided"]
    with user_errors():
        cold = compile_notice(console, stages)
        if not cold and not force:
            typer.echo("geometry kernels already compiled: nothing to do")
            return
        import icosphere
        from imdnet.noise import gaussian_normal_noise
        from imdnet.pipeline import denoise_mesh, load_default_model

        t = time.perf_counter()
        V, F = icosphere.icosphere(3)  # 642 vertices: every kernel of the pipeline runs, quickly
        V = V * [1.0, 1.5, 2.0]
        noisy = gaussian_normal_noise(V, F, 0.3, seed=0)
        net, _ = load_default_model()
        with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(), console=console,
                      transient=True) as bar:
            task = bar.add_task("warm-up", total=None)
            denoise_mesh(noisy, F, net, progress=lambda st, fr: bar.update(task, description=f"warm-up: {st}"))
        left = cold_stages(stages)
    if left:
        typer.echo(f"warm-up done in {time.perf_counter() - t:.1f} s, but numba did not cache: {', '.join(left)} "
                   "(is the cache folder writable? see NUMBA_CACHE_DIR)")
        raise typer.Exit(1)
    typer.echo(f"geometry kernels compiled in {time.perf_counter() - t:.1f} s")
