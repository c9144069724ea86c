"""XXH3-128 (xxHash 0.8, seed 0, default secret), in pure Python: rmw_zenoh's GID function.

rmw_zenoh hashes an entity's liveliness key expression with it (simplified_xxhash3.cpp, the
portable path of the reference code). Written from the algorithm's description; checked against
the reference implementation's sanity vectors in the tests. Only short inputs are hashed here
(one key per publisher), so speed does not matter; every length is supported.
"""
from __future__ import annotations

M64 = (1 << 64) - 1

PRIME32_1, PRIME32_2, PRIME32_3 = 0x9E3779B1, 0x85EBCA77, 0xC2B2AE3D
PRIME64_1, PRIME64_2, PRIME64_3 = 0x9E3779B185EBCA87, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9
PRIME64_4, PRIME64_5 = 0x85EBCA77C2B2AE63, 0x27D4EB2F165667C5
PRIME_MX1, PRIME_MX2 = 0x165667919E3779F9, 0x9FB21C651E98DF25

SECRET = bytes.fromhex(
    "b8fe6c3923a44bbe7c01812cf721ad1cded46de9839097db7240a4a4b7b3671f"
    "cb79e64eccc0e578825ad07dccff7221b8084674f743248ee03590e6813a264c"
    "3c2852bb91c300cb88d0658b1b532ea371644897a20df94e3819ef46a9deacd8"
    "a8fa763fe39c343ff9dcbbc7c70b4f1d8a51e04bcdb45931c89f7ec9d9787364"
    "eac5ac8334d3ebc3c581a0fffa1363eb170ddd51b7f0da49d316552629d4689e"
    "2b16be587d47a1fc8ff8b8d17ad031ce45cb3a8f95160428afd7fbcabb4b407e")
STRIPE_LEN, SECRET_CONSUME_RATE, ACC_NB = 64, 8, 8
MIDSIZE_MAX, MIDSIZE_STARTOFFSET, MIDSIZE_LASTOFFSET, SECRET_SIZE_MIN = 240, 3, 17, 136


def _r64(b: bytes, i: int) -> int:
    return int.from_bytes(b[i:i + 8], "little")


def _r32(b: bytes, i: int) -> int:
    return int.from_bytes(b[i:i + 4], "little")


def _mul128_fold64(a: int, b: int) -> int:
    p = a * b
    return (p & M64) ^ (p >> 64)


def _avalanche(h: int) -> int:
    h ^= h >> 37
    h = (h * PRIME_MX1) & M64
    return h ^ (h >> 32)


def _xxh64_avalanche(h: int) -> int:
    h ^= h >> 33
    h = (h * PRIME64_2) & M64
    h ^= h >> 29
    h = (h * PRIME64_3) & M64
    return h ^ (h >> 32)


def _swap64(x: int) -> int:
    return int.from_bytes(x.to_bytes(8, "little"), "big")


def _len_1to3(d: bytes, n: int) -> tuple[int, int]:
    combined_l = (d[0] << 16) | (d[n >> 1] << 24) | d[n - 1] | (n << 8)
    swapped = int.from_bytes(combined_l.to_bytes(4, "little"), "big")
    combined_h = ((swapped << 13) | (swapped >> 19)) & 0xFFFFFFFF
    low = _xxh64_avalanche(combined_l ^ (_r32(SECRET, 0) ^ _r32(SECRET, 4)))
    high = _xxh64_avalanche(combined_h ^ (_r32(SECRET, 8) ^ _r32(SECRET, 12)))
    return low, high


def _len_4to8(d: bytes, n: int) -> tuple[int, int]:
    keyed = (_r32(d, 0) + (_r32(d, n - 4) << 32)) ^ (_r64(SECRET, 16) ^ _r64(SECRET, 24))
    m = keyed * ((PRIME64_1 + (n << 2)) & M64)
    low, high = m & M64, m >> 64
    high = (high + (low << 1)) & M64
    low ^= high >> 3
    low ^= low >> 35
    low = (low * PRIME_MX2) & M64
    low ^= low >> 28
    return low, _avalanche(high)


def _len_9to16(d: bytes, n: int) -> tuple[int, int]:
    input_lo = _r64(d, 0)
    input_hi = _r64(d, n - 8)
    m = (input_lo ^ input_hi ^ (_r64(SECRET, 32) ^ _r64(SECRET, 40))) * PRIME64_1
    low, high = m & M64, m >> 64
    low = (low + ((n - 1) << 54)) & M64
    input_hi ^= _r64(SECRET, 48) ^ _r64(SECRET, 56)
    high = (high + input_hi + (input_hi & 0xFFFFFFFF) * (PRIME32_2 - 1)) & M64
    low ^= _swap64(high)
    h = low * PRIME64_2
    h_low, h_high = h & M64, ((h >> 64) + high * PRIME64_2) & M64
    return _avalanche(h_low), _avalanche(h_high)


def _mix16(d: bytes, i: int, s: int) -> int:
    return _mul128_fold64(_r64(d, i) ^ _r64(SECRET, s), _r64(d, i + 8) ^ _r64(SECRET, s + 8))


def _mix32(acc: tuple[int, int], d: bytes, i1: int, i2: int, s: int) -> tuple[int, int]:
    low, high = acc
    low = (low + _mix16(d, i1, s)) & M64
    low ^= (_r64(d, i2) + _r64(d, i2 + 8)) & M64
    high = (high + _mix16(d, i2, s + 16)) & M64
    high ^= (_r64(d, i1) + _r64(d, i1 + 8)) & M64
    return low, high


def _finish_mid(acc: tuple[int, int], n: int) -> tuple[int, int]:
    low, high = acc
    h_low = (low + high) & M64
    h_high = (low * PRIME64_1 + high * PRIME64_4 + n * PRIME64_2) & M64
    return _avalanche(h_low), (-_avalanche(h_high)) & M64


def _len_17to128(d: bytes, n: int) -> tuple[int, int]:
    acc = ((n * PRIME64_1) & M64, 0)
    for k in (3, 2, 1):   # the inner pairs first, as many as the length reaches
        if n > 32 * k:
            acc = _mix32(acc, d, 16 * k, n - 16 * (k + 1), 32 * k)
    acc = _mix32(acc, d, 0, n - 16, 0)
    return _finish_mid(acc, n)


def _len_129to240(d: bytes, n: int) -> tuple[int, int]:
    acc = ((n * PRIME64_1) & M64, 0)
    for i in range(4):
        acc = _mix32(acc, d, 32 * i, 32 * i + 16, 32 * i)
    acc = (_avalanche(acc[0]), _avalanche(acc[1]))
    for i in range(4, n // 32):
        acc = _mix32(acc, d, 32 * i, 32 * i + 16, MIDSIZE_STARTOFFSET + 32 * (i - 4))
    acc = _mix32(acc, d, n - 16, n - 32, SECRET_SIZE_MIN - MIDSIZE_LASTOFFSET - 16)
    return _finish_mid(acc, n)


def _accumulate_512(acc: list[int], d: bytes, i: int, s: int) -> None:
    for lane in range(ACC_NB):
        value = _r64(d, i + 8 * lane)
        key = value ^ _r64(SECRET, s + 8 * lane)
        acc[lane ^ 1] = (acc[lane ^ 1] + value) & M64
        acc[lane] = (acc[lane] + (key & 0xFFFFFFFF) * (key >> 32)) & M64


def _scramble(acc: list[int], s: int) -> None:
    for lane in range(ACC_NB):
        a = acc[lane] ^ (acc[lane] >> 47) ^ _r64(SECRET, s + 8 * lane)
        acc[lane] = (a * PRIME32_1) & M64


def _merge(acc: list[int], s: int, start: int) -> int:
    result = start
    for i in range(4):
        result += _mul128_fold64(acc[2 * i] ^ _r64(SECRET, s + 16 * i),
                                 acc[2 * i + 1] ^ _r64(SECRET, s + 16 * i + 8))
    return _avalanche(result & M64)


def _long(d: bytes, n: int) -> tuple[int, int]:
    acc = [PRIME32_3, PRIME64_1, PRIME64_2, PRIME64_3, PRIME64_4, PRIME32_2, PRIME64_5, PRIME32_1]
    stripes_per_block = (len(SECRET) - STRIPE_LEN) // SECRET_CONSUME_RATE
    block_len = STRIPE_LEN * stripes_per_block
    blocks = (n - 1) // block_len
    for b in range(blocks):
        for s in range(stripes_per_block):
            _accumulate_512(acc, d, b * block_len + s * STRIPE_LEN, s * SECRET_CONSUME_RATE)
        _scramble(acc, len(SECRET) - STRIPE_LEN)
    for s in range(((n - 1) - block_len * blocks) // STRIPE_LEN):
        _accumulate_512(acc, d, blocks * block_len + s * STRIPE_LEN, s * SECRET_CONSUME_RATE)
    _accumulate_512(acc, d, n - STRIPE_LEN, len(SECRET) - STRIPE_LEN - 7)   # the last stripe
    low = _merge(acc, 11, (n * PRIME64_1) & M64)
    high = _merge(acc, len(SECRET) - 64 - 11, ~(n * PRIME64_2) & M64)
    return low, high


def xxh3_128(data: bytes) -> tuple[int, int]:
    """(low64, high64) of XXH3_128bits(data): the two halves of the reference's XXH128_hash_t."""
    d, n = bytes(data), len(data)
    if n == 0:
        return (_xxh64_avalanche(_r64(SECRET, 64) ^ _r64(SECRET, 72)),
                _xxh64_avalanche(_r64(SECRET, 80) ^ _r64(SECRET, 88)))
    if n <= 3:
        return _len_1to3(d, n)
    if n <= 8:
        return _len_4to8(d, n)
    if n <= 16:
        return _len_9to16(d, n)
    if n <= 128:
        return _len_17to128(d, n)
    if n <= MIDSIZE_MAX:
        return _len_129to240(d, n)
    return _long(d, n)
