"""Default settings of the FBA stream, in a module that imports nothing.

The CLI shows them in ``retarget --help``, which must not import the network stack.
"""

#: Largest FBA packet a sender writes and a receiver accepts [bytes].
DEFAULT_MAX_PACKET_BYTES = 1400
#: An intra frame every this many frames [frames].
DEFAULT_INTRA_INTERVAL = 50
#: Multiplier of every parameter's quantisation step (1-31) [-].
DEFAULT_QUANT_SCALE = 8
