"""Kagami clip: retarget a whole mocap clip offline and measure it (``kagami retarget CLIP.bvh``)."""
