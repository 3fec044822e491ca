// Batch articulated-body algorithm for hair chains (ball joints), one kernel, two precisions.
//
// Build options (set by _aba_opencl.py):
//   -DREAL=float|double  -DW=1|2|4|8|16 (chains per work item, in SIMD lanes)
//   -DNL=<links per chain>  -DFORCING=0|1 (external forces/wind)  -DHEAD=0|1 (moving head)
//   -DUSE_FP64 when REAL=double  -DMIDPOINT=0|1 (scheme: 0 "euler" as MuJoCo, 1 "midpoint":
//   the velocity-product terms at omega + dt/2 omega_dot from a predictor ABA, see _aba_reference.step)
//   -DOUT_FP64 (outputs written as double, also from the float kernel) -DBOUNDARY=0|1 (boundary
//   targets) -DBSPRING=0|1 (and their springs); float builds add -cl-denorms-are-zero
//   -DCONTACT=0|1 (head collision, see below) -DCONTACT_SDF=0|1 (a head grid of
//   SDF_NX x SDF_NY x SDF_NZ nodes) -DNCAPS=<capsule colliders>
// Memory layout: every offset (PL_*, PC_*, SL_*, SC_*, C_*, CAP_*, FR_* and the sizes NPL, NPC,
// NSL, NSC, NPARAM, NSTATE, C_FRAMES, CAP_SIZE, FR_SIZE) is a #define generated from the slot
// tables of _aba_opencl.py (Layout.header, prepended to this file); a slot of a feature the build
// lacks is not defined at all. Per chain (structure of arrays, lanes innermost: chains grouped W
// at a time), group g's parameter p is at params[(g*NPARAM + p)*W + lane] (link i's slot x at
// p = i*NPL + PL_x, the chain's slots from NL*NPL on) and its state value s at
// state[(g*NSTATE + s)*W + lane] (link i's q and omega at i*NSL + SL_Q / SL_W, the boundary
// springs' state from NL*NSL on). Shared by all chains, consts holds the scalars C_* (time step,
// gravity, the grid's origin and cell, the contact constants, the capsules, CAP_SIZE values each)
// and from C_FRAMES one row of FR_SIZE values per frame (its start time, length and the boundary
// springs' propagator). sdf is the head grid (REAL, x-major as numpy's C order).
// Contact (as _chain_model.contact_link_forces): a penalty force at each link's distal point,
// head space, summed over the grid and the capsules, each link's point PL_CLR outside.
// The outputs are written straight into the host's final (chain-major) arrays, see chain_steps.
// Math as in _aba_reference.py: spatial vectors (angular, linear) in body coordinates, the
// head as a moving base with gravity folded into its acceleration, implicit joint damping
// added to D_i, semi-implicit Euler, q <- q * exp(dt*omega/2) normalised.

#if defined(USE_FP64) || defined(OUT_FP64)
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#endif
#ifdef OUT_FP64
#define OUT double
#else
#define OUT REAL
#endif

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#if W == 1
#define V REAL
#define LD(off, p) ((p)[(off)])
#define ST(x, off, p) ((p)[(off)] = (x))
#define SEL(a, b, c) ((c) ? (b) : (a))
#else
#define V CAT(REAL, W)
// the buffers are the device's own allocations and every offset is a whole number of V, so
// V-aligned: plain vector accesses (PoCL calls out of line for vload/vstore and select)
#define LD(off, p) (((__global const V*)(p))[(off)])
#define ST(x, off, p) (((__global V*)(p))[(off)] = (x))
#define SEL(a, b, c) ((c) ? (b) : (a))
#endif
#define K(x) ((REAL)(x))

#ifndef CONTACT
#define CONTACT 0
#endif

typedef struct { V x, y, z; } V3;
typedef struct { V x, y, z, w; } V4;
typedef struct { V a[9]; } M3;             // general 3x3, row major
typedef struct { V xx, yy, zz, xy, xz, yz; } S3;  // symmetric 3x3

#define PUT_M3(arr, M)                                                                              \
    do {                                                                                        \
        (arr)[0] = (M).a[0]; (arr)[1] = (M).a[1]; (arr)[2] = (M).a[2]; (arr)[3] = (M).a[3];     \
        (arr)[4] = (M).a[4]; (arr)[5] = (M).a[5]; (arr)[6] = (M).a[6]; (arr)[7] = (M).a[7];     \
        (arr)[8] = (M).a[8];                                                                    \
    } while (0)
inline M3 m3_of(const V* e) {
    M3 r;
    r.a[0] = e[0]; r.a[1] = e[1]; r.a[2] = e[2]; r.a[3] = e[3]; r.a[4] = e[4];
    r.a[5] = e[5]; r.a[6] = e[6]; r.a[7] = e[7]; r.a[8] = e[8];
    return r;
}
#define GET_M3(arr) m3_of(arr)
inline V3 v3(V x, V y, V z) { V3 r; r.x = x; r.y = y; r.z = z; return r; }
inline V3 cross3(V3 a, V3 b) { return v3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x); }
inline V3 add3(V3 a, V3 b) { return v3(a.x + b.x, a.y + b.y, a.z + b.z); }
inline V3 sub3(V3 a, V3 b) { return v3(a.x - b.x, a.y - b.y, a.z - b.z); }
inline V3 scl3(V s, V3 a) { return v3(s * a.x, s * a.y, s * a.z); }
inline V3 mv(M3 m, V3 v) {
    return v3(m.a[0] * v.x + m.a[1] * v.y + m.a[2] * v.z, m.a[3] * v.x + m.a[4] * v.y + m.a[5] * v.z,
              m.a[6] * v.x + m.a[7] * v.y + m.a[8] * v.z);
}
inline V3 mtv(M3 m, V3 v) {
    return v3(m.a[0] * v.x + m.a[3] * v.y + m.a[6] * v.z, m.a[1] * v.x + m.a[4] * v.y + m.a[7] * v.z,
              m.a[2] * v.x + m.a[5] * v.y + m.a[8] * v.z);
}
inline V3 sv(S3 s, V3 v) {
    return v3(s.xx * v.x + s.xy * v.y + s.xz * v.z, s.xy * v.x + s.yy * v.y + s.yz * v.z,
              s.xz * v.x + s.yz * v.y + s.zz * v.z);
}
// (the 3x3 code is written out without loops: loops over an M3's entries keep it in memory,
// and PoCL then copies M3 values with memcpy calls)
#define EACH9(X) X(0, 0) X(0, 1) X(0, 2) X(1, 0) X(1, 1) X(1, 2) X(2, 0) X(2, 1) X(2, 2)
inline M3 mm(M3 p, M3 q) {
    M3 r;
#define MM_(i, j) r.a[3 * i + j] = p.a[3 * i] * q.a[j] + p.a[3 * i + 1] * q.a[3 + j] + p.a[3 * i + 2] * q.a[6 + j];
    EACH9(MM_)
#undef MM_
    return r;
}
inline M3 s2m(S3 s) {
    M3 r;
    r.a[0] = s.xx; r.a[1] = s.xy; r.a[2] = s.xz;
    r.a[3] = s.xy; r.a[4] = s.yy; r.a[5] = s.yz;
    r.a[6] = s.xz; r.a[7] = s.yz; r.a[8] = s.zz;
    return r;
}
// E^T S E for symmetric S (result symmetric)
inline S3 sandwich_s(M3 E, S3 S) {
    M3 T = mm(s2m(S), E);
    S3 r;
    r.xx = E.a[0] * T.a[0] + E.a[3] * T.a[3] + E.a[6] * T.a[6];
    r.yy = E.a[1] * T.a[1] + E.a[4] * T.a[4] + E.a[7] * T.a[7];
    r.zz = E.a[2] * T.a[2] + E.a[5] * T.a[5] + E.a[8] * T.a[8];
    r.xy = E.a[0] * T.a[1] + E.a[3] * T.a[4] + E.a[6] * T.a[7];
    r.xz = E.a[0] * T.a[2] + E.a[3] * T.a[5] + E.a[6] * T.a[8];
    r.yz = E.a[1] * T.a[2] + E.a[4] * T.a[5] + E.a[7] * T.a[8];
    return r;
}
// E^T B E for general B
inline M3 sandwich_g(M3 E, M3 B) {
    M3 T = mm(B, E);
    M3 r;
#define SG_(i, j) r.a[3 * i + j] = E.a[i] * T.a[j] + E.a[3 + i] * T.a[3 + j] + E.a[6 + i] * T.a[6 + j];
    EACH9(SG_)
#undef SG_
    return r;
}
inline M3 quat_mat(V4 q) {
    M3 r;
    V x = q.x, y = q.y, z = q.z, w = q.w;
    r.a[0] = K(1) - K(2) * (y * y + z * z); r.a[1] = K(2) * (x * y - z * w); r.a[2] = K(2) * (x * z + y * w);
    r.a[3] = K(2) * (x * y + z * w); r.a[4] = K(1) - K(2) * (x * x + z * z); r.a[5] = K(2) * (y * z - x * w);
    r.a[6] = K(2) * (x * z - y * w); r.a[7] = K(2) * (y * z + x * w); r.a[8] = K(1) - K(2) * (x * x + y * y);
    return r;
}
inline V4 qmul(V4 a, V4 b) {
    V4 r;
    r.x = a.w * b.x + b.w * a.x + a.y * b.z - a.z * b.y;
    r.y = a.w * b.y + b.w * a.y + a.z * b.x - a.x * b.z;
    r.z = a.w * b.z + b.w * a.z + a.x * b.y - a.y * b.x;
    r.w = a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z;
    return r;
}
#if W == 1
#define ANY(c) (c)
#else
// any(): PoCL's is an out-of-line call (spilling every live vector register), so an OR tree
// over the halves instead: the mask lanes are -1 (true) or 0
#ifdef USE_FP64
#define VI CAT(long, W)
#else
#define VI CAT(int, W)
#endif
#define OR2_(c) ((c).lo | (c).hi)
inline int any_mask(const VI c) {
#if W == 16
    return OR2_(OR2_(OR2_(OR2_(c)))) != 0;
#elif W == 8
    return OR2_(OR2_(OR2_(c))) != 0;
#elif W == 4
    return OR2_(OR2_(c)) != 0;
#else
    return OR2_(c) != 0;
#endif
}
#define ANY(c) any_mask(c)
#endif

// unit quaternion of the rotation vector v. The per-step rotation is small, so the fast path
// is a polynomial in |v|^2 (no sqrt, no trig), exact to rounding for |v| <= 0.5 rad; a lane
// with a larger angle takes the library sincos instead (computed only when some lane of the
// group needs it, and selected per lane, so a chain's bits never depend on its neighbours).
inline V4 qexp3(V3 v) {
    const V th2 = v.x * v.x + v.y * v.y + v.z * v.z;
    const V x2 = K(0.25) * th2;  // (th/2)^2 <= 1/16 on the fast path
#ifdef USE_FP64
    // sin(x)/(2x) and cos(x), Taylor to x^12 (remainder < 1e-17 here)
    V s = K(0.5) * (K(1) + x2 * (K(-1.0 / 6) + x2 * (K(1.0 / 120) + x2 * (K(-1.0 / 5040) + x2 * (K(1.0 / 362880) + x2 * (K(-1.0 / 39916800) + x2 * K(1.0 / 6227020800)))))));
    V c = K(1) + x2 * (K(-0.5) + x2 * (K(1.0 / 24) + x2 * (K(-1.0 / 720) + x2 * (K(1.0 / 40320) + x2 * (K(-1.0 / 3628800) + x2 * K(1.0 / 479001600))))));
#else
    // float: Taylor to x^8 (remainder < 3e-11 here)
    V s = K(0.5) * (K(1) + x2 * (K(-1.0 / 6) + x2 * (K(1.0 / 120) + x2 * (K(-1.0 / 5040) + x2 * K(1.0 / 362880)))));
    V c = K(1) + x2 * (K(-0.5) + x2 * (K(1.0 / 24) + x2 * (K(-1.0 / 720) + x2 * K(1.0 / 40320))));
#endif
    if (ANY(th2 > K(0.25))) {
#define BIG (th2 > K(0.25))
        const V th = sqrt(SEL((V)K(1), th2, BIG));
        V cl;
        const V sl = sincos(K(0.5) * th, &cl);
        s = SEL(s, sl / th, BIG);
        c = SEL(c, cl, BIG);
#undef BIG
    }
    V4 r;
    r.x = s * v.x; r.y = s * v.y; r.z = s * v.z; r.w = c;
    return r;
}
// rotation vector of a unit quaternion (short way round): 2 atan2(|v|, w) / |v| * v, branch
// free, with atan2 by Cephes' range reduction and polynomial (float: atanf, 3 ranges; double:
// atan's rational P/Q with MOREBITS), ~1 ulp, and the divisions shared: one (float) or two
// (double). For |v| -> 0 the factor tends to 2 / w, which the same expression gives
// (atan(x) = x (1 - x^2 / 3 ...)); |v| is clamped away from 0 only to keep 0/0 out (the factor
// then multiplies a zero vector).
inline V3 qlog3(V4 q) {
    const V sg = SEL((V)K(1), (V)K(-1), q.w < K(0));
    const V x = sg * q.x, y = sg * q.y, z = sg * q.z, w = sg * q.w;
    const V n = sqrt(x * x + y * y + z * z);
#ifdef USE_FP64
    const REAL t_mid = 0.66;
    const V ns = SEL(n, (V)K(1e-300), n < K(1e-300));  // (fmax is a call in PoCL)
#else
    const REAL t_mid = 0.4142135623730950f;
    const V ns = SEL(n, (V)K(1e-30), n < K(1e-30));
#endif
    const V c2v = SEL((V)K(0), (V)K(1), n > K(2.414213562373095) * w);
    const V c1v = SEL((V)K(0), (V)K(1), n > t_mid * w);
    const V c1 = c1v - c2v;  // middle range only
    // num/den: (n, w) low, (n - w, n + w) middle, (-w, n) high
    const V num = n - c1 * w - c2v * (n + w);
    const V den = w + c1 * n + c2v * (n - w);
    const V off = c2v * K(1.5707963267948966) + c1 * K(0.7853981633974483);
#ifdef USE_FP64
    const V t = num / den;
    const V zz = t * t;
    const V pp = (((K(-8.750608600031904122785E-1) * zz + K(-1.615753718733365076637E1)) * zz + K(-7.500855792314704667340E1)) * zz + K(-1.228866684490136173410E2)) * zz + K(-6.485021904942025371773E1);
    const V qq = ((((zz + K(2.485846490142306297962E1)) * zz + K(1.650270098316988542046E2)) * zz + K(4.328810604912902668951E2)) * zz + K(4.853903996359136964868E2)) * zz + K(1.945506571482613964425E2);
    // 2 (off + MOREBITS + t + t z p / q) / n, over the one denominator q n
    const V offm = off + (c2v + K(0.5) * c1) * K(6.123233995736765886130E-17);
    const V f = K(2) * (offm * qq + t * (qq + zz * pp)) / (qq * ns);
#else
    const V inv = K(1) / (den * ns);
    const V t = num * (ns * inv);  // num / den
    const V zz = t * t;
    const V pp = ((K(8.05374449538e-2) * zz - K(1.38776856032E-1)) * zz + K(1.99777106478E-1)) * zz - K(3.33329491539E-1);
    const V f = K(2) * (off + (pp * zz * t + t)) * (den * inv);  // 2 atan / n
#endif
    return v3(f * x, f * y, f * z);
}

#if CONTACT
#if W == 1
#define VIDX int
#define CVT_I(x) convert_int(x)
#define CVT_R(x) CAT(convert_, REAL)(x)
#else
#define VIDX CAT(int, W)
#define CVT_I(x) CAT(convert_int, W)(x)
#define CVT_R(x) CAT(CAT(convert_, REAL), W)(x)
#endif
inline V dot3(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
// one collider part's force on the point, added to *fl (link coordinates): d, n the signed
// distance and outward normal (head axes), vl the point's velocity (link coordinates), vh the
// head-fixed point's velocity (head axes), Rh the link's axes in head axes
inline void contact_part(const V d, const V3 n, const V clr, const V m, const REAL kc, const REAL cc, const M3 Rh,
                         const V3 vl, const V3 vh, V3* fl) {
    const V delta = clr - d;
    const V3 nl = mtv(Rh, n);
#if HEAD
    const V vn = dot3(vl, nl) - dot3(vh, n);
#else
    const V vn = dot3(vl, nl);
#endif
    V mag = kc * delta - cc * vn;
    mag = SEL((V)K(0), m * mag, (delta > K(0)) && (mag > K(0)));
    *fl = add3(*fl, scl3(mag, nl));
}
#if CONTACT_SDF
#define SDF_NYZ (SDF_NY * SDF_NZ)
inline V gather(__global const REAL* restrict sdf, const VIDX k) {
#if W == 1
    return sdf[k];
#else
    union { VIDX v; int s[W]; } ki;
    union { V v; REAL s[W]; } r;
    ki.v = k;
    for (int l = 0; l < W; ++l) r.s[l] = sdf[ki.s[l]];
    return r.v;
#endif
}
// the grid's distance and normalised trilinear gradient: Colliders.sdf_distance, term by term
inline V sdf_part(__global const REAL* restrict sdf, __global const REAL* restrict cs, const V3 p, V3* n) {
    const REAL ic = cs[C_SDF_ICELL];
    __global const REAL* o = cs + C_SDF_ORIGIN;
    const V gx = (p.x - o[0]) * ic, gy = (p.y - o[1]) * ic, gz = (p.z - o[2]) * ic;
#define CLAMP_(g, hi) SEL(SEL(g, (V)K(0), g < K(0)), (V)K(hi), g > K(hi))
    const V cx = CLAMP_(gx, SDF_NX - 1), cy = CLAMP_(gy, SDF_NY - 1), cz = CLAMP_(gz, SDF_NZ - 1);
#undef CLAMP_
    const V ox = gx - cx, oy = gy - cy, oz = gz - cz;
    const V outside = sqrt(ox * ox + oy * oy + oz * oz) * cs[C_SDF_CELL];
    // floor of a value >= 0 is its truncation; the last cell holds the upper face
    VIDX ix = CVT_I(cx), iy = CVT_I(cy), iz = CVT_I(cz);
    ix = SEL(ix, (VIDX)(SDF_NX - 2), ix > SDF_NX - 2);
    iy = SEL(iy, (VIDX)(SDF_NY - 2), iy > SDF_NY - 2);
    iz = SEL(iz, (VIDX)(SDF_NZ - 2), iz > SDF_NZ - 2);
    const V tx = cx - CVT_R(ix), ty = cy - CVT_R(iy), tz = cz - CVT_R(iz);
    const VIDX k0 = ix * SDF_NYZ + iy * SDF_NZ + iz;
    const V c000 = gather(sdf, k0), c001 = gather(sdf, k0 + 1);
    const V c010 = gather(sdf, k0 + SDF_NZ), c011 = gather(sdf, k0 + SDF_NZ + 1);
    const V c100 = gather(sdf, k0 + SDF_NYZ), c101 = gather(sdf, k0 + SDF_NYZ + 1);
    const V c110 = gather(sdf, k0 + SDF_NYZ + SDF_NZ), c111 = gather(sdf, k0 + SDF_NYZ + SDF_NZ + 1);
    const V c00 = c000 + tz * (c001 - c000);
    const V c01 = c010 + tz * (c011 - c010);
    const V c10 = c100 + tz * (c101 - c100);
    const V c11 = c110 + tz * (c111 - c110);
    const V c0 = c00 + ty * (c01 - c00);
    const V c1 = c10 + ty * (c11 - c10);
    const V d = c0 + tx * (c1 - c0);
    const V dgx = c1 - c0;
    const V dgy = (c01 - c00) + tx * ((c11 - c10) - (c01 - c00));
    const V dz0 = (c001 - c000) + ty * ((c011 - c010) - (c001 - c000));
    const V dz1 = (c101 - c100) + ty * ((c111 - c110) - (c101 - c100));
    const V dgz = dz0 + tx * (dz1 - dz0);
    V nn = sqrt(dgx * dgx + dgy * dgy + dgz * dgz);
    nn = SEL(nn, (V)K(1e-30), nn < K(1e-30));
    *n = v3(dgx / nn, dgy / nn, dgz / nn);
    return d + outside;
}
#endif
// capsule c of the consts: signed distance and outward normal (Colliders.capsule_distance)
inline V capsule_part(__global const REAL* restrict cs, const int c, const V3 p, V3* n) {
    __global const REAL* cp = cs + C_CAPS + CAP_SIZE * c;
    const V3 ab = v3((V)cp[CAP_AB], (V)cp[CAP_AB + 1], (V)cp[CAP_AB + 2]);
    const V3 pa = v3(p.x - cp[CAP_A], p.y - cp[CAP_A + 1], p.z - cp[CAP_A + 2]);
    V t = dot3(pa, ab) * cp[CAP_IAB2];
    t = SEL(SEL(t, (V)K(0), t < K(0)), (V)K(1), t > K(1));
    const V3 rel = sub3(pa, scl3(t, ab));
    V dist = sqrt(dot3(rel, rel));
    const V ds = SEL(dist, (V)K(1e-30), dist < K(1e-30));
    *n = v3(rel.x / ds, rel.y / ds, rel.z / ds);
    return dist - cp[CAP_R];
}
#endif

// The moving base (root frame) at time t: head rotation Rw, root spatial velocity (w, u) and
// acceleration (aw, au, gravity folded in) in root coordinates, root world position.
inline void base_state(const REAL t, const V3 hrot, const V3 htr, const V3 rxe, const V3 pivot, const V3 e,
                       const V hstart, const V ihdur, const V3 grav, const V3 root, M3* Rw, V3* w, V3* u,
                       V3* aw, V3* au, V3* proot) {
#if HEAD
    V uu = (t - hstart) * ihdur;
    const V inside = SEL((V)K(0), (V)K(1), (uu > K(0)) && (uu < K(1)));
    uu = SEL(SEL(uu, (V)K(0), uu < K(0)), (V)K(1), uu > K(1));  // clamp (a call in PoCL)
    const V s = uu * uu * uu * (K(10) - K(15) * uu + K(6) * uu * uu);
    const V ds = inside * K(30) * uu * uu * (K(1) - uu) * (K(1) - uu) * ihdur;
    const V dds = inside * K(60) * uu * (K(1) - uu) * (K(1) - K(2) * uu) * (ihdur * ihdur);
    const M3 R = quat_mat(qexp3(scl3(s, hrot)));
    *Rw = R;
    const V3 Tl = mtv(R, htr);
    const V3 rt = add3(rxe, Tl);
    *w = scl3(ds, hrot);
    *u = scl3(ds, rt);
    *aw = scl3(dds, hrot);
    *au = sub3(sub3(scl3(dds, rt), scl3(ds * ds, cross3(hrot, Tl))), mtv(R, grav));
    *proot = add3(add3(mv(R, e), pivot), scl3(s, htr));
#else
    M3 I;
#define ID_(i, j) I.a[3 * i + j] = (V)K(i == j ? 1 : 0);
    EACH9(ID_)
#undef ID_
    *Rw = I;
    *w = v3((V)K(0), (V)K(0), (V)K(0));
    *u = *w;
    *aw = *w;
    *au = v3(-grav.x, -grav.y, -grav.z);
    *proot = root;
#endif
}

#if BOUNDARY && BSPRING
// one frame of a boundary point's spring for coordinate k of a chain's springs, whose state starts
// at bs[k0] (see chain_steps): -> target + e
inline V spring_step(const V tg, __global REAL* bs, const int k0, const int k, const REAL H, const REAL p00,
                     const REAL p01, const REAL p10, const REAL p11) {
    const V e = LD(k0 + SC_BE + k, bs), de0 = LD(k0 + SC_BDE + k, bs);
    const V pt = LD(k0 + SC_BPREV + k, bs), pr = LD(k0 + SC_BRATE + k, bs);
    const V rate = (tg - pt) / H;
    const V de = de0 - (rate - pr);  // the target's velocity jumps, the point's does not
    const V en = p00 * e + p01 * de;
    ST(en, k0 + SC_BE + k, bs);
    ST(p10 * e + p11 * de, k0 + SC_BDE + k, bs);
    ST(tg, k0 + SC_BPREV + k, bs);
    ST(rate, k0 + SC_BRATE + k, bs);
    return tg + en;
}
#endif

// Store the lanes of x to dst[off + lane * stride] for the nv valid lanes (chains < B).
#if W == 1
#define PUT(x, dst, off, stride) \
    do { if (nv > 0) (dst)[(off)] = (OUT)(x); } while (0)
#else
#define PUT(x, dst, off, stride)                                                  \
    do {                                                                          \
        union { V v; REAL s[W]; } t_;                                             \
        t_.v = (x);                                                               \
        for (int l_ = 0; l_ < nv; ++l_) (dst)[(off) + (long)l_ * (stride)] = (OUT)t_.s[l_]; \
    } while (0)
#endif

// Advance every chain by nsteps steps of dt from time t0 (frame f's row of the consts; the state
// in place, device layout), then write frame f (of F) of the host's final arrays, for chains b < B:
//   pts, vel: (B, F, NL+1, 3) world points and point velocities at t0 + nsteps*dt
//   oq: (B, F, NL, 4), ow: (B, F, NL, 3) the joint state
//   bnd: (B, F, NL+1, 2, 3) world boundary targets pts[j] + Rlink(min(j, NL-1)) boff[j, s]
//        (BOUNDARY only; boff the chain's PC_BOFF slot, (NL+1)*6 values); with BSPRING the
//        boundary points instead: target + e, the offset e integrated exactly over the frame
//        (length H) by the 2x2 propagator p.. of e'' = -ks e - kd e', the target moving linearly,
//        as _chain_model.assemble_result does; the state's SC_BE, SC_BDE, SC_BPREV, SC_BRATE slots
//        hold per chain (NL+1)*6 values each of e, e', the previous target and its rate (set by the
//        host at t = 0)
//   run: (f, nsteps, F, B)
__kernel void chain_steps(__global const REAL* restrict params, __global const REAL* restrict consts,
                          __global REAL* restrict state, __global const REAL* restrict sdf,
                          __global OUT* restrict pts, __global OUT* restrict vel, __global OUT* restrict oq,
                          __global OUT* restrict ow, __global OUT* restrict bnd, const int4 run) {
    const int g = get_global_id(0);
    const int f = run.x, nsteps = run.y, F = run.z, B = run.w;
    __global const REAL* fr = consts + C_FRAMES + FR_SIZE * f;
    const REAL t0 = fr[FR_T0], dt = consts[C_DT];
    __global const REAL* P = params;
    const int pb = g * NPARAM;
    const int pc = pb + NL * NPL;
#define PLINK(i, f) LD(pb + (i) * NPL + (f), P)
#define PCH(f) LD(pc + (f), P)

    V4 qs[NL];
    V3 ws[NL];
    for (int i = 0; i < NL; ++i) {
        const int sq = g * NSTATE + NSL * i + SL_Q, sw = g * NSTATE + NSL * i + SL_W;
        qs[i].x = LD(sq, state); qs[i].y = LD(sq + 1, state); qs[i].z = LD(sq + 2, state); qs[i].w = LD(sq + 3, state);
        ws[i] = v3(LD(sw, state), LD(sw + 1, state), LD(sw + 2, state));
    }
    // stored 3x3 matrices element by element (copying an M3 out of an array of M3 is a memcpy call)
    V Es[NL][9], DBS[NL][9];
    S3 DAS[NL];
    V3 cwS[NL], cuS[NL], pwS[NL], puS[NL], DuS[NL];

    const V3 grav = v3((V)consts[C_GRAV], (V)consts[C_GRAV + 1], (V)consts[C_GRAV + 2]);
    const V3 root = v3(PCH(PC_ROOT), PCH(PC_ROOT + 1), PCH(PC_ROOT + 2));
    const V3 hrot = v3(PCH(PC_HROT), PCH(PC_HROT + 1), PCH(PC_HROT + 2));
    const V3 htr = v3(PCH(PC_HTRANS), PCH(PC_HTRANS + 1), PCH(PC_HTRANS + 2));
    const V3 pivot = v3(PCH(PC_PIVOT), PCH(PC_PIVOT + 1), PCH(PC_PIVOT + 2));
    const V3 e = sub3(root, pivot);
    const V3 rxe = cross3(hrot, e);
    const V hstart = PCH(PC_HSTART), ihdur = K(1) / PCH(PC_HDUR);
#if FORCING
    const V3 fpush = v3(PCH(PC_FORCE), PCH(PC_FORCE + 1), PCH(PC_FORCE + 2));
    const V3 wind = v3(PCH(PC_WIND), PCH(PC_WIND + 1), PCH(PC_WIND + 2));
    const V drag = PCH(PC_DRAG), fstart = PCH(PC_START), fdur = PCH(PC_DUR);
    const V ifdur = K(1) / SEL(fdur, (V)K(1), fdur <= K(0));
    const V gamp = PCH(PC_GAMP), gom = PCH(PC_GFREQ), gph = PCH(PC_GPHASE);
#endif

#if MIDPOINT
    V3 qdP[NL];  // the predictor's joint accelerations
#define NIT 2
#else
#define NIT 1
#endif
    for (int n = 0; n < nsteps; ++n) {
        const REAL t = t0 + (REAL)n * dt;
        // ---- the moving base at time t
        V3 w0, u0, aw0, au0;
        M3 Rw0;
        V3 proot;
        base_state(t, hrot, htr, rxe, pivot, e, hstart, ihdur, grav, root, &Rw0, &w0, &u0, &aw0, &au0, &proot);
#if FORCING
        V xe = (t - fstart) * ifdur;
        V sx = sinpi(xe);
        V env = SEL((V)K(0), sx * sx, (fdur > K(0)) && (xe >= K(0)) && (xe <= K(1)));
        V eg = env * (K(1) + gamp * sin(gom * t + gph));
        // the push force and the wind, in root coordinates (then carried down the chain)
        const V3 fp0 = mtv(Rw0, scl3(eg, fpush));
        const V3 wv0 = mtv(Rw0, scl3(eg, wind));
#endif
        for (int it = 0; it < NIT; ++it) {
        V3 w = w0, u = u0, aw = aw0, au = au0;
#if FORCING
        V3 fp = fp0, wv = wv0;
#endif
#if CONTACT
        // the distal points in head space: the root plus the joint rotations alone
        M3 Rh;
#define ID_(i, j) Rh.a[3 * i + j] = (V)K(i == j ? 1 : 0);
        EACH9(ID_)
#undef ID_
        V3 xh = root;
        const REAL kc = consts[C_KC], ccd = consts[C_CC];
#endif
        // ---- pass 1: velocities and bias forces, root to tip
        for (int i = 0; i < NL; ++i) {
            if (i > 0) {
                const V ry = -PLINK(i - 1, PL_LEN);
                u.x -= ry * w.z;
                u.z += ry * w.x;
            }
            const M3 R = quat_mat(qs[i]);
            M3 E;
#define TR_(i, j) E.a[3 * i + j] = R.a[3 * j + i];
            EACH9(TR_)
#undef TR_
            PUT_M3(Es[i], E);
#if MIDPOINT
            const V3 om = it ? add3(ws[i], scl3((V)(K(0.5) * dt), qdP[i])) : ws[i];
#else
            const V3 om = ws[i];
#endif
            w = add3(mv(E, w), om);
            u = mv(E, u);
            cwS[i] = cross3(w, om);
            cuS[i] = cross3(u, om);
            const V m = PLINK(i, PL_M);
            const V cy = K(-0.5) * PLINK(i, PL_LEN);
            // h = I v with the COM at (0, cy, 0): c x u = (cy u.z, 0, -cy u.x)
            const V3 hw = v3(PLINK(i, PL_AXX) * w.x + m * cy * u.z, PLINK(i, PL_AYY) * w.y,
                             PLINK(i, PL_AZZ) * w.z - m * cy * u.x);
            const V3 hu = v3(m * (u.x - cy * w.z), m * u.y, m * (u.z + cy * w.x));
            V3 pw = add3(cross3(w, hw), cross3(u, hu));
            V3 pu = cross3(w, hu);
#if FORCING
            // push and wind in link coordinates; COM velocity, w x c = (-w.z cy, 0, w.x cy)
            fp = mv(E, fp);
            wv = mv(E, wv);
            const V3 vc = v3(u.x - w.z * cy, u.y, u.z + w.x * cy);
            const V3 fl = add3(scl3(PLINK(i, PL_WT), fp), scl3(drag, sub3(wv, vc)));
            // p -= (c x f, f)
            pw.x -= cy * fl.z;
            pw.z += cy * fl.x;
            pu = sub3(pu, fl);
#endif
#if CONTACT
            {
                const V l = PLINK(i, PL_LEN);
                Rh = mm(Rh, R);
                xh = v3(xh.x - Rh.a[1] * l, xh.y - Rh.a[4] * l, xh.z - Rh.a[7] * l);  // point i+1
                // the point's velocity u + w x r, r = (0, -l, 0)
                const V3 vl = v3(u.x + l * w.z, u.y, u.z - l * w.x);
#if HEAD
                const V3 vh = add3(u0, cross3(w0, sub3(xh, root)));
#else
                const V3 vh = vl;  // unused
#endif
                const V clr = PLINK(i, PL_CLR);
                V3 fc = v3((V)K(0), (V)K(0), (V)K(0));
                V3 nrm;
                V dist;
#if CONTACT_SDF
                dist = sdf_part(sdf, consts, xh, &nrm);
                contact_part(dist, nrm, clr, m, kc, ccd, Rh, vl, vh, &fc);
#endif
                for (int c = 0; c < NCAPS; ++c) {
                    dist = capsule_part(consts, c, xh, &nrm);
                    contact_part(dist, nrm, clr, m, kc, ccd, Rh, vl, vh, &fc);
                }
                // p -= (r x f, f): r x f = (-l f.z, 0, l f.x)
                pw.x += l * fc.z;
                pw.z -= l * fc.x;
                pu = sub3(pu, fc);
            }
#endif
            pwS[i] = pw;
            puS[i] = pu;
        }
        // ---- pass 2: articulated inertias, tip to root. With D = A + dt c I, the ball joint's
        // Ia = IA - U D^-1 U^T (U = [A; B^T]) is [[dtc D^-1 A, dtc D^-1 B], [., C - B^T D^-1 B]]
        // (A - A D^-1 A = dtc D^-1 A since A D^-1 = I - dtc D^-1), products without cancellation.
        S3 A, C;
        M3 Bm;
        V3 pAw, pAu;
        A.xx = A.yy = A.zz = A.xy = A.xz = A.yz = (V)K(0);
        C = A;
#define Z_(i, j) Bm.a[3 * i + j] = (V)K(0);
        EACH9(Z_)
#undef Z_
        pAw = v3((V)K(0), (V)K(0), (V)K(0));
        pAu = pAw;
        for (int i = NL - 1; i >= 0; --i) {
            const V m = PLINK(i, PL_M);
            const V mcy = K(-0.5) * m * PLINK(i, PL_LEN);
            A.xx += PLINK(i, PL_AXX);
            A.yy += PLINK(i, PL_AYY);
            A.zz += PLINK(i, PL_AZZ);
            Bm.a[2] += mcy;
            Bm.a[6] -= mcy;
            C.xx += m;
            C.yy += m;
            C.zz += m;
            pAw = add3(pAw, pwS[i]);
            pAu = add3(pAu, puS[i]);
            // joint torque: spring on the rest deviation, damping
            V4 rc;
            rc.x = PLINK(i, PL_RX); rc.y = PLINK(i, PL_RX + 1); rc.z = PLINK(i, PL_RX + 2); rc.w = PLINK(i, PL_RX + 3);
            const V3 phi = qlog3(qmul(rc, qs[i]));
            const V kk = PLINK(i, PL_K), cc = PLINK(i, PL_C);
            const V3 uv = v3(-kk * phi.x - cc * ws[i].x - pAw.x, -kk * phi.y - cc * ws[i].y - pAw.y,
                             -kk * phi.z - cc * ws[i].z - pAw.z);
            // D = A + dt c I, inverted by cofactors
            const V dtc = dt * cc;
            const V dxx = A.xx + dtc, dyy = A.yy + dtc, dzz = A.zz + dtc;
            S3 Di;
            Di.xx = dyy * dzz - A.yz * A.yz;
            Di.yy = dxx * dzz - A.xz * A.xz;
            Di.zz = dxx * dyy - A.xy * A.xy;
            Di.xy = A.xz * A.yz - A.xy * dzz;
            Di.xz = A.xy * A.yz - A.xz * dyy;
            Di.yz = A.xy * A.xz - dxx * A.yz;
            const V idet = K(1) / (dxx * Di.xx + A.xy * Di.xy + A.xz * Di.xz);
            Di.xx *= idet; Di.yy *= idet; Di.zz *= idet; Di.xy *= idet; Di.xz *= idet; Di.yz *= idet;
            // DA = D^-1 A (symmetric: D^-1 and A commute), DB = D^-1 B
            S3 DA;
            DA.xx = Di.xx * A.xx + Di.xy * A.xy + Di.xz * A.xz;
            DA.yy = Di.xy * A.xy + Di.yy * A.yy + Di.yz * A.yz;
            DA.zz = Di.xz * A.xz + Di.yz * A.yz + Di.zz * A.zz;
            DA.xy = Di.xx * A.xy + Di.xy * A.yy + Di.xz * A.yz;
            DA.xz = Di.xx * A.xz + Di.xy * A.yz + Di.xz * A.zz;
            DA.yz = Di.xy * A.xz + Di.yy * A.yz + Di.yz * A.zz;
            const M3 DB = mm(s2m(Di), Bm);
            const V3 Du = sv(Di, uv);
            DAS[i] = DA;
            PUT_M3(DBS[i], DB);
            DuS[i] = Du;
            if (i == 0) break;
            S3 Aa, Ca;
            Aa.xx = dtc * DA.xx; Aa.yy = dtc * DA.yy; Aa.zz = dtc * DA.zz;
            Aa.xy = dtc * DA.xy; Aa.xz = dtc * DA.xz; Aa.yz = dtc * DA.yz;
            M3 Ba;
#define SC_(i, j) Ba.a[3 * i + j] = dtc * DB.a[3 * i + j];
            EACH9(SC_)
#undef SC_
            // B^T DB, symmetric part only
#define BTDB(i0, j0) (Bm.a[i0] * DB.a[j0] + Bm.a[3 + i0] * DB.a[3 + j0] + Bm.a[6 + i0] * DB.a[6 + j0])
            Ca.xx = C.xx - BTDB(0, 0); Ca.yy = C.yy - BTDB(1, 1); Ca.zz = C.zz - BTDB(2, 2);
            Ca.xy = C.xy - BTDB(0, 1); Ca.xz = C.xz - BTDB(0, 2); Ca.yz = C.yz - BTDB(1, 2);
#undef BTDB
            const V3 cw = cwS[i], cu = cuS[i];
            const V3 paw = add3(add3(pAw, sv(Aa, cw)), add3(mv(Ba, cu), sv(A, Du)));
            const V3 pau = add3(add3(pAu, mtv(Ba, cw)), add3(sv(Ca, cu), mtv(Bm, Du)));
            // to the parent: rotate by E^T, shift by r = (0, ry, 0)
            const M3 E = GET_M3(Es[i]);
            const S3 A2 = sandwich_s(E, Aa);
            const M3 B2 = sandwich_g(E, Ba);
            const S3 C2 = sandwich_s(E, Ca);
            const V ry = -PLINK(i - 1, PL_LEN);
            const V ry2 = ry * ry;
            A.xx = A2.xx + K(2) * ry * B2.a[2] + ry2 * C2.zz;
            A.yy = A2.yy;
            A.zz = A2.zz - K(2) * ry * B2.a[6] + ry2 * C2.xx;
            A.xy = A2.xy + ry * B2.a[5];
            A.xz = A2.xz - ry * B2.a[0] + ry * B2.a[8] - ry2 * C2.xz;
            A.yz = A2.yz - ry * B2.a[3];
            // B + r x C: row 0 += ry C row 2, row 2 -= ry C row 0
            Bm = B2;
            Bm.a[0] += ry * C2.xz; Bm.a[1] += ry * C2.yz; Bm.a[2] += ry * C2.zz;
            Bm.a[6] -= ry * C2.xx; Bm.a[7] -= ry * C2.xy; Bm.a[8] -= ry * C2.xz;
            C = C2;
            const V3 fu = mtv(E, pau);
            pAu = fu;
            pAw = mtv(E, paw);
            pAw.x += ry * fu.z;
            pAw.z -= ry * fu.x;
        }
        // ---- pass 3: accelerations root to tip, then the semi-implicit Euler update
        for (int i = 0; i < NL; ++i) {
            if (i > 0) {
                const V ry = -PLINK(i - 1, PL_LEN);
                au.x -= ry * aw.z;
                au.z += ry * aw.x;
            }
            const M3 E = GET_M3(Es[i]);
            aw = add3(mv(E, aw), cwS[i]);
            au = add3(mv(E, au), cuS[i]);
            const V3 qdd = sub3(DuS[i], add3(sv(DAS[i], aw), mv(GET_M3(DBS[i]), au)));
            aw = add3(aw, qdd);
#if MIDPOINT
            if (it == 0) {
                qdP[i] = qdd;
                continue;
            }
#endif
            const V3 om = add3(ws[i], scl3((V)dt, qdd));
            ws[i] = om;
            V4 qn = qmul(qs[i], qexp3(scl3((V)dt, om)));
            // |qn| = 1 to rounding (both factors are unit): one Newton step of 1/sqrt from 1
            const V inv = K(1.5) - K(0.5) * (qn.x * qn.x + qn.y * qn.y + qn.z * qn.z + qn.w * qn.w);
            qn.x *= inv; qn.y *= inv; qn.z *= inv; qn.w *= inv;
            qs[i] = qn;
        }
        }  // it
    }
    for (int i = 0; i < NL; ++i) {
        const int sq = g * NSTATE + NSL * i + SL_Q, sw = g * NSTATE + NSL * i + SL_W;
        ST(qs[i].x, sq, state); ST(qs[i].y, sq + 1, state); ST(qs[i].z, sq + 2, state); ST(qs[i].w, sq + 3, state);
        ST(ws[i].x, sw, state); ST(ws[i].y, sw + 1, state); ST(ws[i].z, sw + 2, state);
    }
    // ---- the host's arrays: joint state, world points, point velocities, boundary targets
    const int nv = min(W, B - g * W);
    const long b0 = (long)g * W;  // the group's first chain
    {
        const long sq = (long)F * NL * 4, sw = (long)F * NL * 3;
        const long oq0 = (b0 * F + f) * NL * 4, ow0 = (b0 * F + f) * NL * 3;
        for (int i = 0; i < NL; ++i) {
            PUT(qs[i].x, oq, oq0 + 4 * i, sq); PUT(qs[i].y, oq, oq0 + 4 * i + 1, sq);
            PUT(qs[i].z, oq, oq0 + 4 * i + 2, sq); PUT(qs[i].w, oq, oq0 + 4 * i + 3, sq);
            PUT(ws[i].x, ow, ow0 + 3 * i, sw); PUT(ws[i].y, ow, ow0 + 3 * i + 1, sw);
            PUT(ws[i].z, ow, ow0 + 3 * i + 2, sw);
        }
    }
    {
        M3 R;
        V3 w, u, aw, au, p;
        base_state(t0 + (REAL)nsteps * dt, hrot, htr, rxe, pivot, e, hstart, ihdur, grav, root, &R, &w, &u, &aw, &au, &p);
        V3 vp = mv(R, u);
        V3 ww = mv(R, w);
        const long sp = (long)F * (NL + 1) * 3;
        const long op0 = (b0 * F + f) * (NL + 1) * 3;
#if BOUNDARY
        const long sbd = (long)F * (NL + 1) * 6;
        const long ob0 = (b0 * F + f) * (NL + 1) * 6;
        const int bb = pc + PC_BOFF;
#if BSPRING
        const int sb4 = g * NSTATE + NL * NSL;
        const REAL H = fr[FR_H], p00 = fr[FR_P], p01 = fr[FR_P + 1], p10 = fr[FR_P + 2], p11 = fr[FR_P + 3];
#define SPRING(tg, c) spring_step((tg), state, sb4, (c), H, p00, p01, p10, p11)
#else
#define SPRING(tg, c) (tg)
#endif
#define BPUT(j, Rl)                                                                            \
        for (int s_ = 0; s_ < 2; ++s_) {                                                       \
            const int k_ = bb + 6 * (j) + 3 * s_;                                               \
            const V3 bt = add3(p, mv((Rl), v3(LD(k_, P), LD(k_ + 1, P), LD(k_ + 2, P))));        \
            const int c_ = 6 * (j) + 3 * s_;                                                   \
            PUT(SPRING(bt.x, c_), bnd, ob0 + c_, sbd);                                           \
            PUT(SPRING(bt.y, c_ + 1), bnd, ob0 + c_ + 1, sbd);                                   \
            PUT(SPRING(bt.z, c_ + 2), bnd, ob0 + c_ + 2, sbd);                                   \
        }
#endif
        PUT(p.x, pts, op0, sp); PUT(p.y, pts, op0 + 1, sp); PUT(p.z, pts, op0 + 2, sp);
        PUT(vp.x, vel, op0, sp); PUT(vp.y, vel, op0 + 1, sp); PUT(vp.z, vel, op0 + 2, sp);
        for (int i = 0; i < NL; ++i) {
            R = mm(R, quat_mat(qs[i]));
#if BOUNDARY
            BPUT(i, R);  // point i, in the frame of link i
#endif
            ww = add3(ww, mv(R, ws[i]));
            const V l = PLINK(i, PL_LEN);
            const V3 seg = v3(-l * R.a[1], -l * R.a[4], -l * R.a[7]);
            vp = add3(vp, cross3(ww, seg));
            p = add3(p, seg);
            const long o = op0 + 3 * (i + 1);
            PUT(p.x, pts, o, sp); PUT(p.y, pts, o + 1, sp); PUT(p.z, pts, o + 2, sp);
            PUT(vp.x, vel, o, sp); PUT(vp.y, vel, o + 1, sp); PUT(vp.z, vel, o + 2, sp);
        }
#if BOUNDARY
        BPUT(NL, R);  // the tip, in the frame of the last link
#undef BPUT
#endif
    }
}
