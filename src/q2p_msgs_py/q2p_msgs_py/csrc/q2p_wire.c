/* The wire's state conversions (wire.py), state by state: the only implementation of them
 * (q2p_native builds it at setup). The rotation conventions are frames.py's: quaternions
 * (w, x, y, z), ZYX Euler angles, NED/FRD <-> ENU/FLU through the two fixed pi turns.
 *
 * Row-major arrays, n states. A 12-state: north, east, down [m], u, v, w [m/s, FRD], roll, pitch,
 * yaw [rad], p, q, r [rad/s, FRD]. Wire values (13): east, north, up [m], the ENU <- FLU quaternion
 * w x y z (w >= 0), FLU velocity [m/s], FLU rates [rad/s]. */
#include <math.h>

#define SQRT_HALF 0.70710678118654757 /* sqrt(1/2), correctly rounded */

/* The ENU <- FLU quaternion of the NED <- FRD one: q_en * q * q_fl with the fixed quaternions
 * q_en = (0, s, s, 0) and q_fl = (0, 1, 0, 0), s = sqrt(1/2), written out; w kept >= 0 so equal
 * attitudes give equal quaternions. Both turns are their own inverses: the same map serves back. */
static void swap_frames(const double q[4], double out[4]) {
    double w = -(q[0] + q[3]) * SQRT_HALF, x = -(q[1] + q[2]) * SQRT_HALF;
    double y = (q[2] - q[1]) * SQRT_HALF, z = (q[3] - q[0]) * SQRT_HALF;
    if (w < 0.0) { w = -w; x = -x; y = -y; z = -z; }
    out[0] = w; out[1] = x; out[2] = y; out[3] = z;
}

/* x (n, 12) NED/FRD states -> wire (n, 13). */
void q2p_wire_from_states(int n, const double *x, double *wire) {
    int i;
    for (i = 0; i < n; ++i) {
        const double *xi = x + 12 * i;
        double *o = wire + 13 * i;
        const double cr = cos(0.5 * xi[6]), sr = sin(0.5 * xi[6]);
        const double cp = cos(0.5 * xi[7]), sp = sin(0.5 * xi[7]);
        const double cy = cos(0.5 * xi[8]), sy = sin(0.5 * xi[8]);
        /* the NED <- FRD quaternion of the ZYX Euler angles */
        const double q[4] = {cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                             cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy};
        swap_frames(q, o + 3);
        o[0] = xi[1]; o[1] = xi[0]; o[2] = -xi[2];
        o[7] = xi[3]; o[8] = -xi[4]; o[9] = -xi[5];
        o[10] = xi[9]; o[11] = -xi[10]; o[12] = -xi[11];
    }
}

/* wire (n, 13) -> x (n, 12). Returns -1, or the first row that is not finite or whose quaternion
 * norm is outside (0.5, 1.5), which it leaves unconverted (wire.py names the rejection). */
int q2p_states_from_wire(int n, const double *wire, double *x) {
    int i, j;
    for (i = 0; i < n; ++i) {
        const double *v = wire + 13 * i;
        double *xi = x + 12 * i;
        double q[4], norm, w, qx, qy, qz, pitch_arg;
        for (j = 0; j < 13; ++j)
            if (!isfinite(v[j])) return i;
        norm = sqrt(v[3] * v[3] + v[4] * v[4] + v[5] * v[5] + v[6] * v[6]);
        if (norm <= 0.5 || norm >= 1.5) return i;
        for (j = 0; j < 4; ++j) q[j] = v[3 + j] / norm;
        swap_frames(q, q);
        w = q[0]; qx = q[1]; qy = q[2]; qz = q[3];
        /* ZYX Euler angles from the entries of R(q) they need; pitch clipped against round-off */
        pitch_arg = -2.0 * (qx * qz - w * qy);
        pitch_arg = pitch_arg < -1.0 ? -1.0 : (pitch_arg > 1.0 ? 1.0 : pitch_arg);
        xi[0] = v[1]; xi[1] = v[0]; xi[2] = -v[2];
        xi[3] = v[7]; xi[4] = -v[8]; xi[5] = -v[9];
        xi[6] = atan2(2.0 * (qy * qz + w * qx), 1.0 - 2.0 * (qx * qx + qy * qy));
        xi[7] = asin(pitch_arg);
        xi[8] = atan2(2.0 * (qx * qy + w * qz), 1.0 - 2.0 * (qy * qy + qz * qz));
        xi[9] = v[10]; xi[10] = -v[11]; xi[11] = -v[12];
    }
    return -1;
}
