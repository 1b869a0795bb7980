"""Videos of episodes (mp4 through imageio-ffmpeg), live or from a recording."""
