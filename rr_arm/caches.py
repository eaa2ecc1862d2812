"""Per-process caches of what does not change between runs: parsed models, joint paths, gains.

A sweep's cases, or a notebook's repeated runs, share the arm's model, its
nominal joint path and often its gains. Each cache is keyed by everything its
value depends on (a model's content, not its file name, and the configs'
values), so a changed input is never served a stale entry; each holds a
bounded number of entries, the least recently used going first.
"""

import collections
import threading
import time

_caches = {}


class Cache:
    """A bounded map from keys to values made on demand, least recently used out first.

    Threads may use one at once; a value is made outside its lock, so two
    threads may make the same one, and the last kept stays.

    Args:
        name: how clear() names it.
        size: the most entries it holds.
    """

    def __init__(self, name, *, size):
        self._entries = collections.OrderedDict()
        self._size = size
        self._lock = threading.Lock()
        _caches[name] = self

    def get(self, key, make):
        """The value for ``key``, made by ``make()`` if there is none yet."""
        with self._lock:
            if key in self._entries:
                self._entries.move_to_end(key)
                return self._entries[key][0]
        start = time.perf_counter()
        value = make()
        self._keep(key, value, time.perf_counter() - start)
        return value

    def kept(self, key):
        """The value kept for ``key``, or None: for a value its user checks before reuse."""
        with self._lock:
            if key not in self._entries:
                return None
            self._entries.move_to_end(key)
            return self._entries[key][0]

    def keep(self, key, value):
        """Keeps ``value`` for ``key`` (made_in is None for it)."""
        self._keep(key, value, None)

    def _keep(self, key, value, seconds):
        with self._lock:
            self._entries[key] = (value, seconds)
            self._entries.move_to_end(key)
            if len(self._entries) > self._size:
                self._entries.popitem(last=False)

    def made_in(self, key):
        """The seconds that making ``key``'s value took (get first)."""
        with self._lock:
            return self._entries[key][1]

    def clear(self):
        with self._lock:
            self._entries.clear()


def clear(*names):
    """Empties the named caches, or every cache (for timings that must start cold)."""
    for name, cache in _caches.items():
        if not names or name in names:
            cache.clear()
