/* JSBSim's properties to the 12-state in the origin's NED (jsbsim_fdm.X8Fdm.x_ned_from_raws): the
 * only implementation of this conversion (q2p_native builds it at setup). The position
 * goes geodetic -> ECEF -> the origin's NED, as geodesy.LocalNed.ned_from_geodetic; the attitude
 * composes the origin's NED <- the local NED under the aircraft <- body (ZYX, frames.py's
 * conventions), since JSBSim's Euler angles are relative to the local NED.
 *
 * raw (n, 12): lat, lon [rad], h [ft], phi, theta, psi [rad], u, v, w [ft/s], p, q, r [rad/s].
 * frame (15): the origin's NED <- ECEF rotation (9, row-major), its ECEF position [m] (3), the
 * WGS84 semi-major axis [m], its eccentricity squared, metres per foot (geodesy's constants).
 * x (n, 12): the 12-states in the origin's NED. */
#include <math.h>

void q2p_x_ned_from_raw(int n, const double *raw, const double *frame, double *x) {
    const double a00 = frame[0], a01 = frame[1], a02 = frame[2];
    const double a10 = frame[3], a11 = frame[4], a12 = frame[5];
    const double a20 = frame[6], a21 = frame[7], a22 = frame[8];
    const double p0x = frame[9], p0y = frame[10], p0z = frame[11];
    const double wgs84_a = frame[12], wgs84_e2 = frame[13], m_per_ft = frame[14];
    int i;
    for (i = 0; i < n; ++i) {
        const double *r = raw + 12 * i;
        double *o = x + 12 * i;
        const double lat = r[0], lon = r[1], h_ft = r[2], phi = r[3], theta = r[4], psi = r[5];
        const double h_m = h_ft * m_per_ft;
        const double sl = sin(lat), cl = cos(lat), so = sin(lon), co = cos(lon);
        const double n_m = wgs84_a / sqrt(1.0 - wgs84_e2 * sl * sl);
        const double dx = (n_m + h_m) * cl * co - p0x, dy = (n_m + h_m) * cl * so - p0y;
        const double dz = (n_m * (1.0 - wgs84_e2) + h_m) * sl - p0z;
        /* ECEF <- local NED at (lat, lon) */
        const double e00 = -sl * co, e01 = -so, e02 = -cl * co;
        const double e10 = -sl * so, e11 = co, e12 = -cl * so;
        const double e20 = cl, e21 = 0.0, e22 = -sl;
        /* origin NED <- local NED */
        const double m00 = a00 * e00 + a01 * e10 + a02 * e20, m02 = a00 * e02 + a01 * e12 + a02 * e22;
        const double m10 = a10 * e00 + a11 * e10 + a12 * e20, m12 = a10 * e02 + a11 * e12 + a12 * e22;
        const double m20 = a20 * e00 + a21 * e10 + a22 * e20, m21 = a20 * e01 + a21 * e11 + a22 * e21;
        const double m22 = a20 * e02 + a21 * e12 + a22 * e22;
        const double m01 = a00 * e01 + a01 * e11 + a02 * e21, m11 = a10 * e01 + a11 * e11 + a12 * e21;
        /* local NED <- body, ZYX; only the columns the Euler angles need */
        const double cr = cos(phi), sr = sin(phi), cp = cos(theta), sp = sin(theta), cy = cos(psi), sy = sin(psi);
        const double b00 = cp * cy, b10 = cp * sy, b20 = -sp;
        const double b01 = sr * sp * cy - cr * sy, b11 = sr * sp * sy + cr * cy, b21 = sr * cp;
        const double b02 = cr * sp * cy + sr * sy, b12 = cr * sp * sy - sr * cy, b22 = cr * cp;
        const double r00 = m00 * b00 + m01 * b10 + m02 * b20, r10 = m10 * b00 + m11 * b10 + m12 * b20;
        const double r20 = m20 * b00 + m21 * b10 + m22 * b20;
        const double r21 = m20 * b01 + m21 * b11 + m22 * b21, r22 = m20 * b02 + m21 * b12 + m22 * b22;
        double pitch_arg = -r20;
        pitch_arg = pitch_arg > -1.0 ? pitch_arg : -1.0; /* clipped against round-off (and NaN) */
        pitch_arg = pitch_arg < 1.0 ? pitch_arg : 1.0;
        o[0] = a00 * dx + a01 * dy + a02 * dz;
        o[1] = a10 * dx + a11 * dy + a12 * dz;
        o[2] = a20 * dx + a21 * dy + a22 * dz;
        o[3] = r[6] * m_per_ft; o[4] = r[7] * m_per_ft; o[5] = r[8] * m_per_ft;
        o[6] = atan2(r21, r22);
        o[7] = asin(pitch_arg);
        o[8] = atan2(r10, r00);
        o[9] = r[9]; o[10] = r[10]; o[11] = r[11];
    }
}
