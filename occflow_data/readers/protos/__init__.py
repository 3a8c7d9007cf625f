"""Protocol buffer definitions (proto2) of WOMD and the challenge submission; *_pb2.py are generated."""
