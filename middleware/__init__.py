"""COSROBE-like studio middleware over Zenoh (paper Sec. III-A, Fig. 2).

keys      -- every key expression, under the versioned root ``studio/v1``
schemas   -- one frozen typed struct per message, explicit encodings
session   -- open Zenoh sessions from deploy/zenoh/*.json5 plus overrides
config    -- the studio config (devices, cameras, overhead rig, services)
service   -- the service base: heartbeat, liveliness, safe subscribers, shutdown
"""
