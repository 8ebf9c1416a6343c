"""The codec's pipeline: a video or a parameter sequence to a stream, and a stream to frames.

The top stage: it joins the analysis, the coding and the renderer; the CLI and programs
call it. Nothing below imports it.
"""
