import os
import tempfile

# numba caches next to the sources; fall back to a writable folder (CI, read-only trees)
os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(tempfile.gettempdir(), "insitu-numba-cache"))
