"""physguide_physics: humanoid model, MuJoCo tracking, contacts; mocap import and retargeting."""
