"""Studio services: one folder per block of the paper's architecture (Fig. 2).

person_tracker   -- per-camera CCD + Kalman 2D tracker (Sec. III-C)
overhead_tracker -- overhead stereo SIR particle filter (Sec. III-D)
handover         -- loss detection and re-initialization (Sec. III-E)
robot_controller -- ROI framing law, kinematics, trajectories, FreeD (Sec. III-F)
rundown          -- run-down scheduler (end of Sec. III-F)
dummy            -- heartbeat-only service for launcher tests
"""
