"""DDPG's replay memory: transitions of one or several streams of episodes, each uint8 frame stored once.

A transition holds the ids of its two frames, so consecutive transitions share theirs; frame stacks are
rebuilt from a per-frame "previous frame" link, and n-step returns follow a per-transition "next
transition of the same episode" link, so several actors' episodes may arrive interleaved (one
``stream`` per actor). ``sample`` draws n-step returns that stop at an episode's end (termination
zeroes the bootstrap, truncation keeps it). ``bytes_per_transition`` reports the memory cost.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Replay"]


class Replay:
    """Transitions of one or several streams of episodes. Frames (H, W, 3) uint8 and joints are stored
    per frame; a transition stores (obs frame id, action, reward, next frame id, terminated, truncated)
    and the id of its successor in the same episode.

    ``start_episode(obs, stream)`` then ``add(action, reward, next_obs, terminated, truncated, stream)``
    per step; each stream (an actor's environment) has its own current episode, and streams may
    interleave freely. Observations with a k-frame stack (H, W, 3k) store their newest frame only.
    """

    def __init__(self, capacity: int, frame_shape: tuple[int, int, int], joints_dim: int, frame_stack: int = 1,
                 seed: int = 0, frame_capacity: int | None = None):
        h, w, c = frame_shape
        self.k = frame_stack
        self.capacity = int(capacity)
        # frames: one more per episode than transitions (room for episodes of >= 4 steps on average)
        self.fcap = frame_capacity or self.capacity + self.capacity // 4 + 2 * frame_stack + 8
        self.frames = np.zeros((self.fcap, h, w, 3), np.uint8)
        self.joints = np.zeros((self.fcap, joints_dim), np.float32)
        self.prev = np.zeros(self.fcap, np.int64)  # abs id of the frame before (itself at an episode start)
        self.obs_id = np.zeros(self.capacity, np.int64)
        self.next_id = np.zeros(self.capacity, np.int64)
        self.action = np.zeros((self.capacity, 2), np.float32)
        self.reward = np.zeros(self.capacity, np.float32)
        self.term = np.zeros(self.capacity, bool)
        self.trunc = np.zeros(self.capacity, bool)
        self.succ = np.full(self.capacity, -1, np.int64)  # abs id of the next transition of its episode, -1: none yet
        self.n_frames = 0  # frames ever written
        self.n = 0  # transitions ever written
        self.n_episodes = 0
        self._cur: dict[int, int] = {}  # stream -> abs id of its current frame
        self._last: dict[int, int] = {}  # stream -> abs id of its episode's last transition, -1: none
        self.rng = np.random.default_rng(seed)

    @property
    def size(self) -> int:
        return min(self.n, self.capacity)

    @property
    def bytes_per_transition(self) -> float:
        frame = self.frames[0].nbytes + self.joints[0].nbytes + self.prev[0].nbytes
        trans = (self.obs_id.itemsize * 2 + self.action[0].nbytes + self.reward.itemsize + 2 + self.succ.itemsize)
        return trans + frame * self.fcap / self.capacity

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.frames, self.joints, self.prev, self.obs_id, self.next_id, self.action,
                                      self.reward, self.term, self.trunc, self.succ))

    def _put_frame(self, obs: dict, prev: int | None) -> int:
        fid = self.n_frames
        s = fid % self.fcap
        img = obs["image"]
        self.frames[s] = img[..., -3:]
        self.joints[s] = obs["joints"]
        self.prev[s] = fid if prev is None else prev
        self.n_frames += 1
        return fid

    def start_episode(self, obs: dict, stream: int = 0) -> None:
        self._cur[stream] = self._put_frame(obs, None)
        self._last[stream] = -1
        self.n_episodes += 1

    def add(self, action, reward: float, next_obs: dict, terminated: bool, truncated: bool, stream: int = 0) -> None:
        if stream not in self._cur:
            raise RuntimeError(f"start_episode(obs, stream={stream}) first")
        cur = self._cur[stream]
        nxt = self._put_frame(next_obs, cur)
        i = self.n % self.capacity
        last = self._last[stream]
        if last >= 0 and last >= self.n - self.capacity + 1:  # the predecessor is still stored
            self.succ[last % self.capacity] = self.n
        self.obs_id[i], self.next_id[i] = cur, nxt
        self.action[i] = action
        self.reward[i] = reward
        self.term[i], self.trunc[i] = terminated, truncated
        self.succ[i] = -1
        self._last[stream] = self.n
        self.n += 1
        self._cur[stream] = nxt

    def _valid(self, idx: np.ndarray) -> np.ndarray:
        """Transitions whose observation's whole frame stack is still stored."""
        oldest = self.n_frames - self.fcap
        ids = self.obs_id[idx]
        ok = ids >= oldest
        for _ in range(self.k - 1):
            ids = np.where(ok, self.prev[ids % self.fcap], ids)
            ok &= ids >= oldest
        return ok

    def _stack(self, fids: np.ndarray) -> np.ndarray:
        """(B,) abs frame ids -> (B, H, W, 3k) with the newest frame last."""
        ids = [fids]
        for _ in range(self.k - 1):
            ids.append(self.prev[ids[-1] % self.fcap])
        ids = ids[::-1]
        return np.concatenate([self.frames[i % self.fcap] for i in ids], axis=-1)

    def sample(self, batch: int, n_step: int = 1, gamma: float = 0.99) -> dict:
        """A batch with n-step returns: obs, action, ret, next_obs, discount (gamma^m, 0 after termination)."""
        if self.size == 0:
            raise RuntimeError("the replay is empty")
        lo = self.n - self.size
        idx = np.empty(0, np.int64)
        while idx.size < batch:
            cand = self.rng.integers(lo, self.n, size=2 * batch)
            cand = cand[self._valid(cand % self.capacity)]
            idx = np.concatenate([idx, cand])[:batch]
        ret = np.zeros(batch, np.float32)
        disc = np.ones(batch, np.float32)
        last = idx.copy()
        alive = np.ones(batch, bool)  # still accumulating
        j = idx.copy()
        for k in range(n_step):
            if k > 0:  # the next transition of the same episode, if there is one yet
                j = np.where(alive, self.succ[j % self.capacity], -1)
            ok = alive & (j >= 0) & (j < self.n)
            jj = np.where(ok, j, 0) % self.capacity
            ret[ok] += disc[ok] * self.reward[jj[ok]]
            disc[ok] *= gamma
            last[ok] = j[ok]
            ended = ok & (self.term[jj] | self.trunc[jj])
            disc[ok & self.term[jj]] = 0.0
            alive &= ok & ~ended
        li = last % self.capacity
        i0 = idx % self.capacity
        o, n = self.obs_id[i0], self.next_id[li]
        return {
            "image": self._stack(o), "joints": self.joints[o % self.fcap],
            "action": self.action[i0], "ret": ret, "discount": disc,
            "next_image": self._stack(n), "next_joints": self.joints[n % self.fcap],
        }
