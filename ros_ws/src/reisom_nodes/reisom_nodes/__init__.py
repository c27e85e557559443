"""reisom_nodes: thin rclpy nodes over reisom_core, the bag player/recorder, the launcher and the ``reisom`` CLI."""
