"""The fused leg physics: MuJoCo's step for this one model as straight-line JAX (`physics`), its
constraint solve (`solver`) and the model constants it reads once (`model`)."""
