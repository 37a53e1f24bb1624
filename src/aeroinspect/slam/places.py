"""Place recognition: a bag of visual words over keyframe descriptors (DBoW2's idea, in
faiss and SciPy), and a keyframe database that answers "which keyframes look like this?".

- :class:`Vocabulary`: ``K`` words in the descriptors' own space. Binary descriptors
  (ORB, 32 bytes) are clustered by k-majority (k-means under the Hamming distance: each
  word is the bitwise majority of the descriptors nearest it) and assigned with faiss'
  exact binary index; float descriptors (the learned front end's unit vectors) by
  spherical k-means (``faiss.Kmeans``) and assigned by inner product. Each word carries an
  inverse document frequency ``log(N / n_w)`` over the training images. The file is a
  ``.npz`` of plain arrays (read with ``allow_pickle=False``).
- :meth:`Vocabulary.bow`: an image's word histogram weighted by tf-idf and L2-normalised;
  the similarity of two images is the cosine of their rows (0–1), so the database
  scores every keyframe at once with one matrix-vector product (dense: 1000 words ×
  3000 keyframes is 12 MB and ~1 ms).
- :class:`PlaceDatabase`: the rows of the keyframes added, by key; :meth:`query` gives
  every keyframe with a positive score, best first.

The vocabularies shipped in ``slam/weights/`` were trained by ``aeroinspect slam
vocabulary`` on images the project renders and generates (their README gives the recipe).
"""

import zipfile
from dataclasses import dataclass
from pathlib import Path

import faiss
import numpy as np

from aeroinspect.errors import InputError

FORMAT = "aeroinspect-vocabulary"
VERSION = 1
WEIGHTS = Path(__file__).parent / "weights"
BUILTIN = {"binary": WEIGHTS / "orb_vocabulary.npz", "float": WEIGHTS / "learned_vocabulary.npz"}


def descriptor_kind(descriptors: np.ndarray) -> str:
    """``binary`` (uint8 rows of packed bits) or ``float``."""
    return "binary" if np.asarray(descriptors).dtype == np.uint8 else "float"


@dataclass
class Vocabulary:
    """Words ``(K, D)`` (uint8 packed bits, or float32 unit rows) and their idf ``(K,)``."""

    words: np.ndarray
    idf: np.ndarray

    def __post_init__(self) -> None:
        self.words = np.ascontiguousarray(self.words)
        self.idf = np.asarray(self.idf, np.float32)
        if self.binary:
            self._index = faiss.IndexBinaryFlat(8 * self.words.shape[1])
        else:
            self.words = self.words.astype(np.float32)
            self._index = faiss.IndexFlatIP(self.words.shape[1])
        self._index.add(self.words)

    @property
    def binary(self) -> bool:
        return descriptor_kind(self.words) == "binary"

    @property
    def kind(self) -> str:
        return descriptor_kind(self.words)

    def __len__(self) -> int:
        return len(self.words)

    def assign(self, descriptors: np.ndarray) -> np.ndarray:
        """The nearest word of every descriptor ``(N,)``."""
        d = np.asarray(descriptors)
        if not len(d):
            return np.zeros(0, np.int64)
        if descriptor_kind(d) != self.kind or d.shape[1] != self.words.shape[1]:
            raise InputError(
                f"descriptors are {d.dtype}×{d.shape[1]}, the vocabulary's words "
                f"{self.words.dtype}×{self.words.shape[1]}"
            )
        d = np.ascontiguousarray(d if self.binary else d.astype(np.float32))
        _, idx = self._index.search(d, 1)
        return idx[:, 0].astype(np.int64)

    def bow(self, descriptors: np.ndarray) -> np.ndarray:
        """The image's tf-idf row ``(K,)``, L2-normalised (all zero without descriptors)."""
        words = self.assign(descriptors)
        counts = np.bincount(words, minlength=len(self)).astype(np.float32)
        v = counts / max(len(words), 1) * self.idf
        norm = float(np.linalg.norm(v))
        if norm > 0:
            v /= norm
        return v

    def save(self, path: Path) -> None:
        np.savez_compressed(
            path, format=np.array(FORMAT), version=np.array(VERSION), words=self.words,
            idf=self.idf,
        )  # fmt: skip

    @classmethod
    def load(cls, path: Path) -> "Vocabulary":
        """Read a vocabulary file; one line naming it when it is not one."""
        try:
            with np.load(path, allow_pickle=False) as z:
                if str(z["format"]) != FORMAT:
                    raise InputError(f"{path}: not an aeroinspect vocabulary")
                if int(z["version"]) > VERSION:
                    raise InputError(
                        f"{path}: vocabulary version {int(z['version'])} is newer than this"
                        f" aeroinspect reads ({VERSION})"
                    )
                words, idf = z["words"], z["idf"]
        except InputError:
            raise
        except FileNotFoundError:
            raise InputError(f"{path}: no such vocabulary file") from None
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise InputError(f"{path}: not a readable vocabulary ({exc})") from None
        if words.ndim != 2 or idf.shape != (len(words),):
            raise InputError(f"{path}: words {words.shape} and idf {idf.shape} do not agree")
        return cls(words, idf)


def builtin_vocabulary(kind: str) -> Vocabulary:
    """The shipped vocabulary for ``binary`` (ORB) or ``float`` (learned) descriptors."""
    return Vocabulary.load(BUILTIN[kind])


def _majority(bits: np.ndarray, labels: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Each cluster's bitwise majority (packed) and its size."""
    order = np.argsort(labels, kind="stable")
    sizes = np.bincount(labels, minlength=k)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    present = sizes > 0
    sums = np.add.reduceat(bits[order], starts[present], axis=0, dtype=np.int32)
    majority = np.zeros((k, bits.shape[1]), np.uint8)
    majority[present] = sums * 2 > sizes[present, None]
    return np.packbits(majority, axis=1), sizes


def _kmajority(x: np.ndarray, k: int, iterations: int, rng: np.random.Generator) -> np.ndarray:
    words = x[rng.choice(len(x), k, replace=False)].copy()
    bits = np.unpackbits(x, axis=1)
    for _ in range(iterations):
        index = faiss.IndexBinaryFlat(8 * x.shape[1])
        index.add(words)
        _, labels = index.search(x, 1)
        new, sizes = _majority(bits, labels[:, 0], k)
        empty = sizes == 0  # re-seed a word nobody chose with a random descriptor
        new[empty] = x[rng.choice(len(x), int(empty.sum()), replace=False)]
        if np.array_equal(new, words):
            break
        words = new
    return words


def train_vocabulary(
    images: list[np.ndarray],
    k: int = 1000,
    iterations: int = 15,
    seed: int = 0,
    max_descriptors: int = 300_000,
) -> Vocabulary:
    """A vocabulary of ``k`` words from the descriptors of ``images`` (one array each;
    at most ``max_descriptors`` drawn for the clustering, all of them for the idf)."""
    images = [np.asarray(d) for d in images if len(d)]
    if not images:
        raise InputError("no descriptors to train a vocabulary on")
    kinds = {descriptor_kind(d) for d in images}
    if len(kinds) > 1:
        raise InputError("the images' descriptors are of different kinds")
    every = np.concatenate(images)
    if len(every) < k:
        raise InputError(f"{len(every)} descriptors are too few for {k} words")
    rng = np.random.default_rng(seed)
    x = every[rng.choice(len(every), min(len(every), max_descriptors), replace=False)]
    if kinds == {"binary"}:
        words = _kmajority(np.ascontiguousarray(x), k, iterations, rng)
    else:
        x = np.ascontiguousarray(x, np.float32)
        km = faiss.Kmeans(x.shape[1], k, niter=iterations, spherical=True, seed=seed)
        km.train(x)
        words = km.centroids
    vocab = Vocabulary(words, np.ones(k, np.float32))
    seen = np.zeros(k, np.int64)
    for d in images:
        seen[np.unique(vocab.assign(d))] += 1
    vocab.idf = np.log(len(images) / np.maximum(seen, 1)).astype(np.float32)
    return vocab


class PlaceDatabase:
    """Keyframe rows by key (a keyframe id, increasing); :meth:`scores` scores them all
    at once. The rows live in a buffer that doubles when full."""

    def __init__(self, vocabulary: Vocabulary) -> None:
        self.vocabulary = vocabulary
        self._n = 0
        self._keys = np.zeros(64, np.int64)
        self._rows = np.zeros((64, len(vocabulary)), np.float32)

    def __len__(self) -> int:
        return self._n

    def add(self, key: int, row: np.ndarray) -> None:
        if self._n == len(self._keys):
            self._keys = np.concatenate([self._keys, np.zeros_like(self._keys)])
            self._rows = np.concatenate([self._rows, np.zeros_like(self._rows)])
        self._keys[self._n], self._rows[self._n] = key, row
        self._n += 1

    def scores(self, row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Keys ``(M,)`` and the cosine of each keyframe's row with ``row``."""
        n = self._n
        return self._keys[:n].copy(), self._rows[:n] @ np.asarray(row, np.float32)

    def query(self, row: np.ndarray) -> list[tuple[int, float]]:
        """Every keyframe with a positive score, best first."""
        keys, s = self.scores(row)
        order = np.argsort(-s, kind="stable")
        return [(int(keys[i]), float(s[i])) for i in order if s[i] > 0]
