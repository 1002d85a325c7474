"""Placing batched work over the devices: a 1-D `Mesh` whose one axis is the lane axis.

Two kinds of batch, two tools:

* Independent runs (the lanes of a sweep or of an HPO batch): `shard_lanes(batched_fn, mesh)` is
  `jit(shard_map(batched_fn))` with every argument and output split on its leading (lane) axis.
  Each device runs the one-device program `batched_fn` on its own block of lanes and nothing is
  communicated, so a lane gets the bits that one device gives it in a batch of the block's size.
  Those equal the bits of the whole batch on one device wherever XLA emits the same arithmetic
  for both batch sizes. A block of one lane does not: XLA drops the size-1 batch axis and emits
  the reductions differently (measured on XLA:CPU: 1-ulp differences in CG's dot products, as
  between one lane run alone and the same lane in a batch of 3 on one device). So a batch of
  ≥ 2 lanes is padded to ≥ 2 lanes per device; blocks of 2 … 16 lanes gave the whole batch's
  bits (tests/algo/sharded_checks.py; the bench's device rows check it on each machine).
* The lanes of one run (DeVine rollouts, line-search candidates): `vmap_lanes(fn, devices)` is
  `jax.vmap(fn)` with the lane axis constrained to the mesh (`NamedSharding`). XLA's partitioner
  then places the rollouts on every device and turns the reductions that follow them (the means
  over pairs in the advantages' statistics and the surrogate gradient, the Gauss–Newton sums of
  the Wasserstein products) into all-reduces: the same sums, added in another order, so equal to
  float rounding.

A lane count that is not a multiple of the device count (or leaves a device one lane) is padded
with copies of the last lane and the copies' outputs are dropped: a copy is a valid input (a zero
would not be: γ = 0, σ = 0), and it makes vmapped loops stop when the lane it copies stops, so no
lane changes and the only cost is the copies' compute.

Several processes (`tdpo_jax.processes.join`: JAX's multi-controller runtime, e.g. one process
per machine): the mesh of a sweep or an HPO batch takes the first devices of every process, in
process order, so the lanes are split over all of them exactly as over as many local devices.
Every process computes the same host inputs and each places only its own devices' blocks
(`place_lanes`); each device still runs the one-device program on its block with nothing
communicated, so a lane's bits do not depend on the number of processes either. Only the
gather of the results (`gather_lanes`) crosses processes, through an XLA all-gather. One run's
lanes (`vmap_lanes`) stay on the devices of one process: the host loop around them (`fit`)
reads its state between chunks, which a state spread over processes would not allow.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

LANE_AXIS = "lanes"
"""The mesh axis name: the leading (batch) axis of every sharded argument."""

Tree = TypeVar("Tree")


def lane_mesh(num_devices: int | None = None, *, every_process: bool = True) -> Mesh:
    """A 1-D mesh over the first `num_devices` local devices of every process (None: all).

    With one process (the usual case) these are `jax.local_devices()[:num_devices]`; in a group
    of processes (`tdpo_jax.processes`), process 0's first devices, then process 1's, and so on
    (None: as many of each as the process with the fewest has, so that every process builds the
    same mesh; `every_process=False`: this process's devices only).

    Raises:
      ValueError: num_devices is not in 1 … the number of local devices (of every process).
    """
    devices = jax.local_devices()
    if jax.process_count() == 1 or not every_process:
        count = len(devices) if num_devices is None else num_devices
        if not 1 <= count <= len(devices):
            raise ValueError(
                f"devices={num_devices} but this process has {len(devices)} local device(s) "
                f"({describe_devices(devices)}); valid: 1 … {len(devices)}"
            )
        return Mesh(np.array(devices[:count]), (LANE_AXIS,))
    per_process = [
        sorted((d for d in jax.devices() if d.process_index == p), key=lambda d: d.id)
        for p in range(jax.process_count())
    ]
    fewest = min(len(owned) for owned in per_process)
    count = fewest if num_devices is None else num_devices
    if not 1 <= count <= fewest:
        raise ValueError(
            f"devices={num_devices} but the processes have {[len(o) for o in per_process]} "
            f"local device(s); valid: 1 … {fewest} (the fewest of any process)"
        )
    return Mesh(np.array([d for owned in per_process for d in owned[:count]]), (LANE_AXIS,))


def describe_devices(devices: Sequence[jax.Device] | None = None) -> str:
    """'platform:kind ×count' for each kind among `devices` (default: all local devices), and
    ' over N processes' when they belong to more than one process."""
    devices = jax.local_devices() if devices is None else list(devices)
    kinds: dict[str, int] = {}
    for device in devices:
        name = f"{device.platform}:{device.device_kind}"
        kinds[name] = kinds.get(name, 0) + 1
    text = ", ".join(f"{name} ×{count}" for name, count in kinds.items())
    owners = {device.process_index for device in devices}
    return text if len(owners) == 1 else f"{text} over {len(owners)} processes"


def lane_count(tree: Any) -> int:
    """The common leading-axis size of every leaf of `tree`.

    Raises:
      ValueError: the leaves disagree, or a leaf has no leading axis.
    """
    sizes = {np.shape(leaf)[0] if np.ndim(leaf) else None for leaf in jax.tree.leaves(tree)}
    if len(sizes) != 1 or None in sizes:
        raise ValueError(f"every argument needs the same leading lane axis, got sizes {sizes}")
    return sizes.pop()


def padded_size(lanes: int, num_devices: int) -> int:
    """Lanes after padding: a multiple of `num_devices` with at least 2 lanes per device once
    there are 2 lanes (a block of one lane compiles to other arithmetic: see the module doc)."""
    block = math.ceil(lanes / num_devices)
    return num_devices * (max(block, 2) if lanes >= 2 else block)


def pad_lanes(tree: Tree, size: int) -> Tree:
    """Every leaf's leading axis grown to `size` with copies of its last lane."""

    def pad(leaf: jax.Array) -> jax.Array:
        extra = size - leaf.shape[0]
        if extra == 0:
            return leaf
        return jnp.concatenate([leaf, jnp.repeat(leaf[-1:], extra, axis=0)])

    return jax.tree.map(pad, tree)


def drop_padding(tree: Tree, lanes: int) -> Tree:
    """Every leaf's first `lanes` lanes (the inverse of `pad_lanes`)."""
    return jax.tree.map(lambda leaf: leaf[:lanes], tree)


def place_lanes(tree: Tree, mesh: Mesh) -> Tree:
    """`tree` moved onto `mesh`, every leaf split on its leading (lane) axis (a multiple of
    `mesh.size`): what `shard_lanes` programs take, placed ahead of time so that a timed call
    moves no data.

    Over several processes every process holds the whole `tree` (each computed the same host
    inputs) and puts only the blocks of its own devices (`jax.make_array_from_callback`): no
    communication.
    """
    placed = NamedSharding(mesh, PartitionSpec(LANE_AXIS))
    if mesh.is_multi_process:

        def place(leaf: Any) -> jax.Array:
            host = np.asarray(leaf)
            return jax.make_array_from_callback(host.shape, placed, lambda index: host[index])

        return jax.tree.map(place, tree)
    return jax.device_put(tree, placed)


def gather_lanes(tree: Tree, lanes: int) -> Tree:
    """The first `lanes` lanes of every leaf of a `shard_lanes` output as host (numpy) arrays,
    on every process: over several processes through an all-gather of the blocks."""
    from jax.experimental import multihost_utils

    if all(getattr(leaf, "is_fully_addressable", True) for leaf in jax.tree.leaves(tree)):
        return jax.device_get(drop_padding(tree, lanes))
    return drop_padding(multihost_utils.process_allgather(tree, tiled=True), lanes)


def process_lanes(lanes: int, mesh: Mesh, process: int | None = None) -> list[int]:
    """The lanes (of `lanes`, padding left out) that `process` (default: this one) computes when
    `run_lanes` splits them over `mesh`: those in the blocks of its devices."""
    process = jax.process_index() if process is None else process
    block = padded_size(lanes, mesh.size) // mesh.size
    owners = [device.process_index for device in mesh.devices.flat]
    return [lane for lane in range(lanes) if owners[lane // block] == process]


def shard_lanes(batched_fn: Callable[..., Any], mesh: Mesh) -> Any:
    """`jit(shard_map(batched_fn))`: each device runs `batched_fn` on its block of lanes.

    `batched_fn` maps arrays with a leading lane axis to outputs with the same lane axis (e.g.
    `jax.vmap(make_train(...))`). The jitted program needs lane counts that are multiples of
    `mesh.size` (`pad_lanes`); its outputs stay split over the devices. It can be `.lower(...)`ed
    and compiled ahead of time like any jitted function.
    """
    lanes = PartitionSpec(LANE_AXIS)
    # check_vma=False: the body never communicates, so JAX's varying-axes typing (which rejects a
    # scan carry that starts replicated and becomes per-device) has nothing to protect here.
    return jax.jit(
        jax.shard_map(batched_fn, mesh=mesh, in_specs=lanes, out_specs=lanes, check_vma=False)
    )


def run_lanes(
    batched_fn: Callable[..., Any], mesh: Mesh, *args: Any, mark_padding: bool = False
) -> Any:
    """`batched_fn(*args)` with its lanes split over `mesh`, padded as needed, padding dropped:
    every lane's outputs as host (numpy) arrays, on every process (`gather_lanes`).

    With `mark_padding`, `batched_fn` gets one more (last) argument: a bool per lane, False on
    the padding copies (e.g. to keep their host callbacks quiet).
    """
    lanes = lane_count(args)
    size = padded_size(lanes, mesh.size)
    padded = pad_lanes(args, size)
    if mark_padding:
        padded = (*padded, jnp.arange(size) < lanes)
    return gather_lanes(shard_lanes(batched_fn, mesh)(*place_lanes(padded, mesh)), lanes)


def vmap_lanes(fn: Callable[..., Any], devices: int) -> Callable[..., Any]:
    """`jax.vmap(fn)`, its lanes placed over the first `devices` local devices when devices > 1.

    For the lanes of one run inside a jitted program: the lane axis of the arguments and of the
    outputs is constrained to the mesh, and the partitioner splits the vmapped work (see the
    module docstring). With devices = 1 it is exactly `jax.vmap(fn)`.
    """
    if devices == 1:
        return jax.vmap(fn)
    mesh = lane_mesh(devices, every_process=False)
    if jax.sharding.get_abstract_mesh().manual_axes:
        raise ValueError(
            f"lane_devices={devices} splits one run's rollouts over devices, but this run is a "
            "lane of a batch already split over devices (a sweep or an HPO batch); use "
            "lane_devices=1 there"
        )
    placed = NamedSharding(mesh, PartitionSpec(LANE_AXIS))

    def mapped(*args: Any) -> Any:
        lanes = lane_count(args)
        args = jax.lax.with_sharding_constraint(
            pad_lanes(args, padded_size(lanes, devices)), placed
        )
        outputs = jax.lax.with_sharding_constraint(jax.vmap(fn)(*args), placed)
        return drop_padding(outputs, lanes)

    return mapped
