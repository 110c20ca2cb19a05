"""Motion capture import: BVH and ASF/AMC readers, rig mapping onto the canonical skeleton."""
