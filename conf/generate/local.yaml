# How `srl-generate` runs its workers (never what they log): `scale.workers` spawned
# processes on this machine, through TorchRL's MultiSyncCollector.
defaults:
  - schema
  - _self_

backend: local
frames_per_batch: 200   # steps per worker per collector batch
shard_steps: 20000      # steps per shard on disk
portable: true          # workers pinned to x86-64-v3 arithmetic: the same bytes on any AVX2 CPU
ray: {}
