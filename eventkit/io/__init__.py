"""Files: the recording format and its reader and writer, safe HDF5 input, crash-tolerant
output, replay files, importers of real recordings, export, conversion and ``info``."""
