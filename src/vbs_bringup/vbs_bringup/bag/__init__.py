"""Bag tools without rclpy: schema, writer, reader, info, playback plan, analysis, plots."""
