/* The arithmetic of wire.py's state conversions, state by state (q2p_msgs_py.native builds it).
 *
 * Each operation is wire.py's, in its order (the scalar functions _wire_from_one_state and
 * _state_from_one_wire, which equal the vectorised numpy path bit for bit): IEEE double
 * arithmetic and sqrt give the same bits in C as in numpy. Built without floating-point
 * contraction (no fused multiply-add). The transcendental functions stay numpy's, called by
 * wire.py on whole arrays: cos and sin of the half angles come in, the arguments of the two
 * arctan2 and of the arcsin go out.
 *
 * Row-major arrays, n states. */
#include <math.h>

#define SQRT_HALF 0.70710678118654757 /* math.sqrt(0.5), correctly rounded */

/* x (n, 12) NED/FRD states, c and s (n, 3) the cosines and sines of half roll, pitch, yaw ->
 * wire (n, 13): ENU position, ENU<-FLU quaternion w x y z (w >= 0), FLU velocity, FLU rates. */
void q2p_wire_from_states(int n, const double *x, const double *c, const double *s, double *wire) {
    int i;
    for (i = 0; i < n; ++i) {
        const double *xi = x + 12 * i, *ci = c + 3 * i, *si = s + 3 * i;
        double *o = wire + 13 * i;
        const double cr = ci[0], cp = ci[1], cy = ci[2], sr = si[0], sp = si[1], sy = si[2];
        /* frames.euler_to_quat_wxyz, then frames.quat_ned_frd_to_enu_flu */
        const double qw = cr * cp * cy + sr * sp * sy;
        const double qx = sr * cp * cy - cr * sp * sy;
        const double qy = cr * sp * cy + sr * cp * sy;
        const double qz = cr * cp * sy - sr * sp * cy;
        double ow = -(qw + qz) * SQRT_HALF, ox = -(qx + qy) * SQRT_HALF;
        double oy = (qy - qx) * SQRT_HALF, oz = (qz - qw) * SQRT_HALF;
        if (ow < 0.0) { ow = -ow; ox = -ox; oy = -oy; oz = -oz; }
        o[0] = xi[1] * 1.0; o[1] = xi[0] * 1.0; o[2] = xi[2] * -1.0;
        o[3] = ow; o[4] = ox; o[5] = oy; o[6] = oz;
        o[7] = xi[3] * 1.0; o[8] = xi[4] * -1.0; o[9] = xi[5] * -1.0;
        o[10] = xi[9] * 1.0; o[11] = xi[10] * -1.0; o[12] = xi[11] * -1.0;
    }
}

/* wire (n, 13) -> x (n, 12) without its Euler angles (columns 6-8 untouched) and args (5, n),
 * one row per argument (numpy then reads contiguous arrays, as its own path does): roll's and
 * yaw's arctan2 arguments (y_roll, y_yaw, x_roll, x_yaw) and pitch's arcsin argument (clipped to
 * [-1, 1]). Returns -1, or the first row that is not finite or whose quaternion norm is outside
 * (0.5, 1.5) (wire.py's numpy path then names the rejection). */
int q2p_states_from_wire(int n, const double *wire, double *x, double *args) {
    int i, j;
    for (i = 0; i < n; ++i) {
        const double *v = wire + 13 * i;
        double *xi = x + 12 * i;
        double qw, qx, qy, qz, norm, w, xx, y, z, pitch_arg;
        for (j = 0; j < 13; ++j)
            if (!isfinite(v[j])) return i;
        qw = v[3]; qx = v[4]; qy = v[5]; qz = v[6];
        norm = sqrt(qw * qw + qx * qx + qy * qy + qz * qz);
        if (norm <= 0.5 || norm >= 1.5) return i;
        qw = qw / norm; qx = qx / norm; qy = qy / norm; qz = qz / norm;
        /* frames.quat_enu_flu_to_ned_frd, then frames.quat_to_euler (which normalises again) */
        w = -(qw + qz) * SQRT_HALF; xx = -(qx + qy) * SQRT_HALF;
        y = (qy - qx) * SQRT_HALF; z = (qz - qw) * SQRT_HALF;
        if (w < 0.0) { w = -w; xx = -xx; y = -y; z = -z; }
        norm = sqrt(w * w + xx * xx + y * y + z * z);
        w = w / norm; xx = xx / norm; y = y / norm; z = z / norm;
        args[i] = 2 * (y * z + w * xx);
        args[n + i] = 2 * (xx * y + w * z);
        args[2 * n + i] = 1 - 2 * (xx * xx + y * y);
        args[3 * n + i] = 1 - 2 * (y * y + z * z);
        pitch_arg = -(2 * (xx * z - w * y));
        args[4 * n + i] = pitch_arg < -1.0 ? -1.0 : (pitch_arg > 1.0 ? 1.0 : pitch_arg);
        xi[0] = v[1] * 1.0; xi[1] = v[0] * 1.0; xi[2] = v[2] * -1.0;
        xi[3] = v[7] * 1.0; xi[4] = v[8] * -1.0; xi[5] = v[9] * -1.0;
        xi[9] = v[10] * 1.0; xi[10] = v[11] * -1.0; xi[11] = v[12] * -1.0;
    }
    return -1;
}
