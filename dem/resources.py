"""What the machine can give a run: the one memory probe every command asks."""
import os


def available_memory():
    """Memory this machine can give a run now [bytes].

    ``MemAvailable`` of ``/proc/meminfo`` (Linux: free pages plus what the
    page cache can give back), else the free physical pages, else 8 GiB.
    """
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def size_text(b):
    """Bytes as ``"1.5 GB"`` or ``"320 MB"`` (binary units)."""
    return f"{b / 2**30:.3g} GB" if b >= 2**30 else f"{b / 2**20:.3g} MB"
