"""Synthetic ground-truth world: YCB objects in a rendered scene, grasped and manipulated by the hand model, with
perception outputs simulated from documented error profiles."""
