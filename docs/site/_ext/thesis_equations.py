"""The thesis equations cvdrake implements, by number: for each, a short name and the formula
as the code implements it, in the project's frame (inertial z down, gravity +g e3, thrust
u_t along -R e3, R body to inertial, z-y-x Euler angles) with the corrections of
docs/ERRATA.md applied ("ERRATA n" is its item n). Gains are written positive with the
signs in the formula (the thesis' k_i < 0 with the opposite sign).

`EQUATIONS` maps "n.m" to (name, LaTeX); the LaTeX is MathJax 3 input for display maths,
without tags, labels or macros of its own. There is an entry for every equation marked
`# implements: (n.m)` in the library and for no other.
"""

EQUATIONS = {
    # ---------------------------------------------------------------- chapter 2
    "2.3": ("rigid-body attitude kinematics on SO(3)",
            r"\dot{R} = R\,\hat{\Omega}"
            r" - \tfrac{k_{\mathrm{orth}}}{2}\,R\,(R^\top R - I)"),
    "2.5": ("adjoint map Adj_R, body to spatial rates",
            r"\mathrm{Adj}_R(\hat{\Omega}) = R\,\hat{\Omega}\,R^\top = (R\,\Omega)^\wedge"),
    "2.6": ("rotational dynamics with rotor drag",
            r"J\dot{\Omega} = \tau - \Omega\times J\Omega - k_r\,\Omega"),
    "2.7": ("translational dynamics, z down (ERRATA 1)",
            r"\begin{aligned}\dot{\chi} &= v\\"
            r" \dot{v} &= g\,e_3 - \frac{u_t}{m}\,R\,e_3 - \frac{k_t}{m}\,v\end{aligned}"),
    "2.8": ("quadrotor input map N_Q",
            r"\begin{bmatrix}u_t\\ \tau_p\\ \tau_q\\ \tau_r\end{bmatrix} ="
            r" \begin{bmatrix}1 & 1 & 1 & 1\\ 0 & -l & 0 & l\\ -l & 0 & l & 0\\"
            r" d & -d & d & -d\end{bmatrix}"
            r" \begin{bmatrix}f_1\\ f_2\\ f_3\\ f_4\end{bmatrix}"),
    "2.9": ("rotor force from pwm, read in kgf, and its inverse (ERRATA 17)",
            r"\begin{aligned}f_i &= g_0\,\big(0.053 + 3.0153\times 10^{-5}\,"
            r"\mathrm{pwm}_i^2\big),\quad g_0 = 9.80665\ \mathrm{N/kgf}\\"
            r" \mathrm{pwm}_i &= \sqrt{\frac{f_i/g_0 - 0.053}{3.0153\times 10^{-5}}}"
            r"\end{aligned}"),
    "2.10": ("tailsitter torque, aerodynamic plus propeller",
             r"\tau = \tau_{\mathrm{aero}} + \tau_{\mathrm{prop}}"),
    "2.11": ("tailsitter aerodynamic torque, right flap delta_r (ERRATA 10)",
             r"\tau_{\mathrm{aero}} = \begin{bmatrix}"
             r"(k_x + p_x\delta_l)\,v_l^2 + (k_x + p_x\delta_r)\,v_r^2\\"
             r" k_y\,(v_l^2 - v_r^2)\\"
             r" (k_z + p_z\delta_l)\,v_l^2 - (k_z + p_z\delta_r)\,v_r^2\end{bmatrix},"
             r"\quad v_s^2 = \frac{2 f_s}{\rho A} + v_{by}^2 + \max(0, v_{bz})^2"),
    "2.12": ("tailsitter propeller torque",
             r"\tau_{\mathrm{prop}} = \begin{bmatrix}0\\ l\,(f_r - f_l)\\"
             r" \kappa\,(f_r - f_l)\end{bmatrix}"),
    "2.13": ("tailsitter total thrust",
             r"u_t = f_l + f_r"),
    "2.14": ("tailsitter input map, U_T to U_RB",
             r"U_{RB} = \begin{bmatrix}u_t\\ \tau\end{bmatrix} = \begin{bmatrix}f_l + f_r\\"
             r" \tau_{\mathrm{aero}} + \tau_{\mathrm{prop}}\end{bmatrix}"),
    # ---------------------------------------------------------------- chapter 3
    "3.1": ("kinematic car-like robot",
            r"\dot{x} = \begin{bmatrix}v\cos x_3\\ v\sin x_3\\ \frac{v}{\ell}\tan x_4\\"
            r" \omega\end{bmatrix}"),
    "3.4": ("dynamic extension of the car's speed",
            r"\begin{aligned}\dot{\zeta}_1 &= \zeta_2, & \dot{\zeta}_2 &= u_1\\"
            r" v &= \bar{v} + \zeta_1, & \omega &= u_2\end{aligned}"),
    "3.5": ("extended car model",
            r"\dot{x} = \begin{bmatrix}(\bar{v} + x_5)\cos x_3\\ (\bar{v} + x_5)\sin x_3\\"
            r" \frac{\bar{v} + x_5}{\ell}\tan x_4\\ 0\\ x_6\\ 0\end{bmatrix}"
            r" + e_6\,u_1 + e_4\,u_2"),
    "3.6": ("virtual outputs of the car on the unit circle",
            r"\hat{y} = \begin{bmatrix}\pi(x)\\ \alpha(x)\end{bmatrix} ="
            r" \begin{bmatrix}\operatorname{atan2}(x_2, x_1)\\ x_1^2 + x_2^2 - 1"
            r"\end{bmatrix}"),
    "3.7": ("decoupling determinant of the car",
            r"\det D(x^\star) = \det\begin{bmatrix}L_{g_1}L_f^2\pi & L_{g_2}L_f^2\pi\\"
            r" L_{g_1}L_f^2\alpha & L_{g_2}L_f^2\alpha\end{bmatrix}"
            r" = -\frac{2\,(\bar{v} + x_5)^2}{\ell\cos^2 x_4}"),
    "3.8": ("transverse coordinates T(x) of the car",
            r"(\eta_1, \eta_2, \eta_3, \xi_1, \xi_2, \xi_3) = T(x) ="
            r" (\pi,\ L_f\pi,\ L_f^2\pi,\ \alpha,\ L_f\alpha,\ L_f^2\alpha)"),
    "3.9": ("the car in transverse coordinates",
            r"\begin{aligned}\dot{\eta}_1 &= \eta_2,\quad \dot{\eta}_2 = \eta_3,\quad"
            r" \dot{\eta}_3 = L_f^3\pi + L_{g_1}L_f^2\pi\,u_1 + L_{g_2}L_f^2\pi\,u_2\\"
            r" \dot{\xi}_1 &= \xi_2,\quad \dot{\xi}_2 = \xi_3,\quad"
            r" \dot{\xi}_3 = L_f^3\alpha + L_{g_1}L_f^2\alpha\,u_1"
            r" + L_{g_2}L_f^2\alpha\,u_2\end{aligned}"),
    "3.10": ("feedback transformation of the car",
             r"\begin{bmatrix}u_1\\ u_2\end{bmatrix} = D^{-1}(x)\left("
             r"\begin{bmatrix}-L_f^3\pi\\ -L_f^3\alpha\end{bmatrix}"
             r" + \begin{bmatrix}v^\parallel\\ v^\pitchfork\end{bmatrix}\right)"),
    "3.11": ("closed loop of the car: two chains of integrators",
             r"\begin{aligned}\dot{\eta}_1 &= \eta_2,\quad \dot{\eta}_2 = \eta_3,\quad"
             r" \dot{\eta}_3 = v^\parallel\\"
             r" \dot{\xi}_1 &= \xi_2,\quad \dot{\xi}_2 = \xi_3,\quad"
             r" \dot{\xi}_3 = v^\pitchfork\end{aligned}"),
    "3.12": ("transversal law of the car, positive gains",
             r"v^\pitchfork = -(k_1\xi_1 + k_2\xi_2 + k_3\xi_3),\quad k_i > 0"),
    "3.13": ("tangential speed law of the car, positive gains",
             r"v^\parallel = \dot{\eta}_3^{\mathrm{ref}} - k_4(\eta_1 - \eta_1^{\mathrm{ref}})"
             r" - k_5(\eta_2 - \eta_2^{\mathrm{ref}}) - k_6(\eta_3 - \eta_3^{\mathrm{ref}}),"
             r"\quad \eta_{i+1}^{\mathrm{ref}} = \dot{\eta}_i^{\mathrm{ref}},\ k_i \ge 0"),
    # ---------------------------------------------------------------- chapter 4
    "4.1": ("attitude kinematics in z-y-x Euler angles",
            r"\dot{\Phi} = M(\Phi)\,\Omega"),
    "4.2": ("Euler-angle rate map M(Phi)",
            r"M(\Phi) = \begin{bmatrix}1 & S_\phi T_\theta & C_\phi T_\theta\\"
            r" 0 & C_\phi & -S_\phi\\ 0 & S_\phi / C_\theta & C_\phi / C_\theta"
            r"\end{bmatrix}"),
    "4.3": ("rigid body in Euler angles, z down (ERRATA 23)",
            r"\begin{aligned}\dot{\Phi} &= M(\Phi)\,\Omega\\"
            r" J\dot{\Omega} &= \tau - \Omega\times J\Omega - k_r\,\Omega\\"
            r" \dot{\chi} &= v\\"
            r" \dot{v} &= g\,e_3 - \frac{u_t}{m}\,R(\Phi)\,e_3 - \frac{k_t}{m}\,v"
            r"\end{aligned}"),
    "4.4": ("z-y-x rotation matrix R(Phi) (ERRATA 3, 4, 5)",
            r"R = \begin{bmatrix}C_\theta C_\psi & C_\psi S_\theta S_\phi - C_\phi S_\psi &"
            r" C_\phi C_\psi S_\theta + S_\phi S_\psi\\"
            r" C_\theta S_\psi & S_\psi S_\theta S_\phi + C_\phi C_\psi &"
            r" C_\phi S_\psi S_\theta - S_\phi C_\psi\\"
            r" -S_\theta & C_\theta S_\phi & C_\theta C_\phi\end{bmatrix}"),
    "4.5": ("Euler model in components, z down (ERRATA 23), drag of (5.2)",
            r"\begin{aligned}\dot{x}_1 &= x_4 + (x_5 S_1 + x_6 C_1)\,T_2,\quad"
            r" \dot{x}_2 = x_5 C_1 - x_6 S_1,\quad \dot{x}_3 = (x_5 S_1 + x_6 C_1)/C_2\\"
            r" J\,(\dot{x}_4, \dot{x}_5, \dot{x}_6) &= \tau - \Omega\times J\Omega"
            r" - k_r\,\Omega,\quad \Omega = (x_4, x_5, x_6)\\"
            r" (\dot{x}_7, \dot{x}_8, \dot{x}_9) &= (x_{10}, x_{11}, x_{12})\\"
            r" \dot{x}_{10} &= -\tfrac{1}{m}(C_1 S_2 C_3 + S_1 S_3)\,u_t"
            r" - \tfrac{k_t}{m}\,x_{10}\\"
            r" \dot{x}_{11} &= -\tfrac{1}{m}(C_1 S_2 S_3 - S_1 C_3)\,u_t"
            r" - \tfrac{k_t}{m}\,x_{11}\\"
            r" \dot{x}_{12} &= g - \tfrac{1}{m}\,C_1 C_2\,u_t - \tfrac{k_t}{m}\,x_{12}"
            r"\end{aligned}"),
    "4.12": ("dynamic extension of the thrust",
             r"\dot{\zeta}_1 = \zeta_2,\quad \dot{\zeta}_2 = u_d,\quad u_t = \zeta_1,"
             r"\quad (x_{13}, x_{14}) = (\zeta_1, \zeta_2)"),
    "4.13": ("extended Euler model, thrust behind two integrators",
             r"\begin{aligned}&\dot{x}_1, \dots, \dot{x}_9 \text{ as in (4.5)},\quad"
             r" \tau = (u_p, u_q, u_r)\\"
             r" &(\dot{x}_{10}, \dot{x}_{11}, \dot{x}_{12}) = g\,e_3"
             r" - \frac{x_{13}}{m}\,R(\Phi)\,e_3 - \frac{k_t}{m}\,(x_{10}, x_{11}, x_{12})\\"
             r" &\dot{x}_{13} = x_{14},\quad \dot{x}_{14} = u_d\end{aligned}"),
    "4.15": ("closest-point parameter varpi",
             r"\varpi(y) = \arg\min_{\lambda\in\mathbb{D}}\|y - \sigma(\lambda)\|,\quad"
             r" \big\langle \sigma(\varpi(y)) - y,\ \sigma'(\varpi(y))\big\rangle = 0"),
    "4.16": ("virtual outputs of the C_V vehicles",
             r"\hat{y} = \begin{bmatrix}\alpha_1\\ \alpha_2\\ \pi_1\\ \pi_2\end{bmatrix} ="
             r" \begin{bmatrix}s_1(\chi)\\ s_2(\chi)\\"
             r" \int_{\lambda_0}^{\varpi(\chi)}\|\sigma'(\lambda)\|\,d\lambda\\ x_3"
             r"\end{bmatrix}"),
    "4.19": ("decoupling determinant of (4.13), no l^2 (ERRATA 22)",
             r"\det D(x) = -\frac{x_{13}^2\cos x_1}{J_x J_y J_z\,m^3\cos x_2}\,"
             r"\frac{\partial \pi_2}{\partial x_3}\,"
             r"\big\langle d_\chi\alpha_1,\ d_\chi\alpha_2\times\sigma'\big\rangle"),
    "4.23": ("feedback transformation of the C_V path-following law",
             r"\begin{bmatrix}u_d\\ u_p\\ u_q\\ u_r\end{bmatrix} = D^{-1}(x)\left("
             r"-\begin{bmatrix}L_f^4\alpha_1\\ L_f^4\alpha_2\\ L_f^4\pi_1\\ L_f^2\pi_2"
             r"\end{bmatrix} + \begin{bmatrix}v^{\xi_1}\\ v^{\xi_2}\\ v^{\eta_1}\\"
             r" v^{\eta_2}\end{bmatrix}\right)"),
    "4.25": ("transversal laws of the C_V vehicles, positive gains",
             r"v^{\xi_j} = -\sum_{i=1}^{4} k_i\,\xi_{ji},\quad k_i > 0,\ j \in \{1, 2\}"),
    "4.26": ("tangential law along the path, positive gains",
             r"v^{\eta_1} = \frac{d^4\eta_{11}^{\mathrm{ref}}}{dt^4}"
             r" - \sum_{i=1}^{4} k_i\,(\eta_{1i} - \eta_{1i}^{\mathrm{ref}}),\quad"
             r" \eta_{1i}^{\mathrm{ref}} = \frac{d^{i-1}\eta_{11}^{\mathrm{ref}}}{dt^{i-1}},"
             r"\ k_i \ge 0"),
    "4.27": ("yaw law on eta_2 = psi, positive gains",
             r"v^{\eta_2} = \ddot{\eta}_{21}^{\mathrm{ref}}"
             r" - k_1(\eta_{21} - \eta_{21}^{\mathrm{ref}})"
             r" - k_2(\eta_{22} - \dot{\eta}_{21}^{\mathrm{ref}}),\quad k_1, k_2 > 0"),
    # ---------------------------------------------------------------- chapter 5
    "5.1": ("input map with rotor 2 failed (ERRATA 6)",
            r"\begin{bmatrix}u_t\\ \tau_p\\ \tau_q\\ \tau_r\end{bmatrix} ="
            r" \begin{bmatrix}1 & 1 & 1\\ 0 & 0 & l\\ -l & l & 0\\ d & d & -d\end{bmatrix}"
            r" \begin{bmatrix}f_1\\ f_3\\ f_4\end{bmatrix},\quad"
            r" \tau_p = l f_4 = \frac{l}{2}\Big(u_t - \frac{\tau_r}{d}\Big)"),
    "5.2": ("quadrotor with rotor 2 off, with drag (ERRATA 6, 23)",
            r"\begin{aligned}\dot{x}_4 &= -\tfrac{J_z - J_y}{J_x}\,x_5 x_6"
            r" - \tfrac{k_r}{J_x}\,x_4 + \tfrac{l}{2J_x}\big(u_t - \tfrac{\tau_r}{d}\big)\\"
            r" \dot{x}_5 &= -\tfrac{J_x - J_z}{J_y}\,x_4 x_6 - \tfrac{k_r}{J_y}\,x_5"
            r" + \tfrac{1}{J_y}\,\tau_q\\"
            r" \dot{x}_6 &= -\tfrac{J_y - J_x}{J_z}\,x_4 x_5 - \tfrac{k_r}{J_z}\,x_6"
            r" + \tfrac{1}{J_z}\,\tau_r\\"
            r" (\dot{x}_{10}, \dot{x}_{11}, \dot{x}_{12}) &= g\,e_3"
            r" - \tfrac{u_t}{m}\,R(\Phi)\,e_3 - \tfrac{k_t}{m}\,(x_{10}, x_{11}, x_{12})"
            r"\quad \text{(other rows as in (4.5))}\end{aligned}"),
    "5.4": ("extended model with rotor 2 off (ERRATA 6, 23)",
            r"\begin{aligned}\dot{x}_4 &= -\tfrac{J_z - J_y}{J_x}\,x_5 x_6"
            r" - \tfrac{k_r}{J_x}\,x_4 + \tfrac{l}{2J_x}\,x_{13} - \tfrac{l}{2J_x d}\,u_r\\"
            r" \dot{x}_5 &= -\tfrac{J_x - J_z}{J_y}\,x_4 x_6 - \tfrac{k_r}{J_y}\,x_5"
            r" + \tfrac{1}{J_y}\,u_q\\"
            r" \dot{x}_6 &= -\tfrac{J_y - J_x}{J_z}\,x_4 x_5 - \tfrac{k_r}{J_z}\,x_6"
            r" + \tfrac{1}{J_z}\,u_r\\"
            r" (\dot{x}_{10}, \dot{x}_{11}, \dot{x}_{12}) &= g\,e_3"
            r" - \tfrac{x_{13}}{m}\,R(\Phi)\,e_3 - \tfrac{k_t}{m}\,(x_{10}, x_{11}, x_{12})\\"
            r" \dot{x}_{13} &= x_{14},\quad \dot{x}_{14} = u_d"
            r"\quad \text{(other rows as in (4.5))}\end{aligned}"),
    "5.6": ("virtual outputs of the failed-rotor law",
            r"\hat{y} = \begin{bmatrix}\alpha_1\\ \alpha_2\\ \pi\end{bmatrix} ="
            r" \begin{bmatrix}s_1(\chi)\\ s_2(\chi)\\"
            r" \int_{\lambda_0}^{\varpi(\chi)}\|\sigma'(\lambda)\|\,d\lambda\end{bmatrix}"),
    "5.8": ("internal coordinates mu_1, mu_2 (ERRATA 7)",
            r"\mu_1 = x_3,\quad \mu_2 = \frac{x_4}{J_z} + \frac{l\,x_6}{2 J_x d}"),
    "5.9": ("Jacobian determinant of T with rotor 2 off",
            r"\det\frac{\partial T}{\partial x} = c\,\frac{-l\,x_{13}^4\,C_1}{2 J_x m^6 d}\,"
            r"\big\langle d_\chi\alpha_1,\ d_\chi\alpha_2\times\sigma'\big\rangle,\quad"
            r" c = -2\sqrt{2}\ \text{(curve of Sec. 5.7, unit } \sigma'\text{)}"),
    "5.11": ("feedback transformation of the failed-rotor law",
             r"\begin{bmatrix}u_d\\ u_q\\ u_r\end{bmatrix} = D^{-1}(x)\left("
             r"-\begin{bmatrix}L_f^4\alpha_1\\ L_f^4\alpha_2\\ L_f^4\pi\end{bmatrix}"
             r" + \begin{bmatrix}v^{\xi_1}\\ v^{\xi_2}\\ v^{\eta}\end{bmatrix}\right)"),
    "5.14": ("body rates with rotor drag and no input",
             r"\begin{aligned}\dot{x}_4 &= -\tfrac{J_z - J_y}{J_x}\,x_5 x_6"
             r" - \tfrac{k_r}{J_x}\,x_4\\"
             r" \dot{x}_5 &= -\tfrac{J_x - J_z}{J_y}\,x_4 x_6 - \tfrac{k_r}{J_y}\,x_5\\"
             r" \dot{x}_6 &= -\tfrac{J_y - J_x}{J_z}\,x_4 x_5 - \tfrac{k_r}{J_z}\,x_6"
             r"\end{aligned}"),
    "5.16": ("Lyapunov function of Lemma 5.6.1",
             r"V(\bar{x}) = \bar{x}^\top P\,\bar{x} = J_x x_4^2 + J_y x_5^2 + J_z x_6^2,"
             r"\quad P = \mathrm{diag}(J_x, J_y, J_z)"),
    # ---------------------------------------------------------------- chapter 6
    "6.4": ("attitude reference exosystem",
            r"\begin{aligned}\dot{R}_d &= R_d\,\hat{\Omega}_d\\"
            r" \dot{\Omega}_d &= u_d\end{aligned}"),
    "6.5": ("distance Lambda on SO(3)",
            r"\Lambda(R_1, R_2) = \|I - R_1^\top R_2\|_F \in [0, 2\sqrt{2}]"),
    "6.10": ("the error function of Example 6.4.3 and its rate",
             r"\begin{aligned}f &= E - E^\top,\quad E = R_d^\top R\\"
             r" \dot{f} &= E\hat{\Omega} - \hat{\Omega}_d E + \hat{\Omega} E^\top"
             r" - E^\top\hat{\Omega}_d\end{aligned}"),
    "6.11": ("first derivative of an error function f (ERRATA 13)",
             r"\begin{aligned}\dot{f} &= (\mathrm{d}_R f)\,R\hat{\Omega}"
             r" + (\mathrm{d}_{R_d} f)\,R_d\hat{\Omega}_d = A\,\Omega + B\,\Omega_d\\"
             r" A &= \partial_\xi f(R\,e^{\hat{\xi}}, R_d)\big|_{\xi=0},\quad"
             r" B = \partial_\xi f(R, R_d\,e^{\hat{\xi}})\big|_{\xi=0}\end{aligned}"),
    "6.12": ("class C_R law with exact derivatives (ERRATA 13, 15)",
             r"\begin{aligned}u &= A^{-1}\big(-B\,u_d - c - K_1 f - K_2\dot{f}\big),"
             r"\quad K_1 = K_1^\top \succ 0,\ K_2 = K_2^\top \succ 0\\"
             r" c &= \frac{d^2}{ds^2}\,f\big(R\,e^{s\hat{\Omega}},"
             r" R_d\,e^{s\hat{\Omega}_d}\big)\Big|_{s=0}\end{aligned}"),
    "6.14": ("printed Lyapunov candidate for (6.19)",
             r"V = \tfrac{1}{2}\|e_\Omega\|^2 + \tfrac{1}{2}\|K_1 f\|^2,\quad"
             r" f = \log(R_d^\top R)^\vee,\ e_\Omega = \Omega - E^\top\Omega_d,"
             r"\quad E = R_d^\top R"),
    "6.15": ("exact rate of the printed V along (6.19) (ERRATA 15)",
             r"\dot{V} = -e_\Omega^\top(K_1 f + K_2 e_\Omega)"
             r" + (K_1 f)^\top K_1\,J_r^{-1}(f)\,e_\Omega"),
    "6.19": ("the law (6.19) as printed; it linearises e_Omega (ERRATA 14)",
             r"\begin{aligned}\hat{u} &= E^\top\hat{u}_d E"
             r" + (E^\top\hat{\Omega}_d - \hat{\Omega}E^\top)\,\hat{\Omega}_d E"
             r" + E^\top\hat{\Omega}_d\,(E\hat{\Omega} - \hat{\Omega}_d E)"
             r" - (K_1 f)^\wedge - (K_2 e_\Omega)^\wedge\\"
             r" E &= R_d^\top R,\quad f = \log(E)^\vee,\quad"
             r" e_\Omega = \Omega - E^\top\Omega_d\end{aligned}"),
    "6.23": ("the local law (6.23), f = E - E^T (ERRATA 16)",
             r"\begin{aligned}u &= D^{-1}\Big(\big(\hat{u}_d E + E^\top\hat{u}_d"
             r" - \dot{E}\hat{\Omega} - \hat{\Omega}\dot{E}^\top + \hat{\Omega}_d\dot{E}"
             r" + \dot{E}^\top\hat{\Omega}_d\big)^\vee - K_1 f - K_2\dot{f}\Big)\\"
             r" D &= \mathrm{tr}(E)\,I - E^\top,\quad \dot{E} = E\hat{\Omega}"
             r" - \hat{\Omega}_d E,\quad f = (E - E^\top)^\vee,\quad E = R_d^\top R"
             r"\end{aligned}"),
    # ---------------------------------------------------------------- chapter 7
    "7.1": ("position and velocity errors",
            r"\begin{aligned}e_\chi &= \chi - \chi_d,\quad e_v = v - \dot{\chi}_d\\"
            r" \dot{e}_\chi &= \dot{\chi} - \dot{\chi}_d = e_v\end{aligned}"),
    "7.2": ("velocity-error dynamics, z down (ERRATA 1)",
            r"\dot{e}_v = \dot{v} - \ddot{\chi}_d = g\,e_3 - \frac{u_t}{m}\,R\,e_3"
            r" - \ddot{\chi}_d"),
    "7.3": ("thrust acceleration T (ERRATA 1)",
            r"T = -\frac{u_t}{m}\,R\,e_3"),
    "7.4": ("error dynamics with the input T",
            r"\begin{aligned}\dot{e}_\chi &= e_v\\"
            r" \dot{e}_v &= g\,e_3 + T - \ddot{\chi}_d\end{aligned}"),
    "7.5": ("tracking law for T",
            r"T = -g\,e_3 + \ddot{\chi}_d - k_x e_\chi - k_v e_v,\quad"
            r" k_x, k_v \text{ symmetric positive definite}"),
    "7.6": ("closed-loop error dynamics",
            r"\begin{aligned}\dot{e}_\chi &= e_v\\"
            r" \dot{e}_v &= -k_x e_\chi - k_v e_v\end{aligned}"),
    "7.7": ("thrust extraction",
            r"u_t = m\,\|T\|"),
    "7.8": ("desired attitude from T (ERRATA 1, 11)",
            r"\begin{aligned}b_{3d} &= -\frac{T}{\|T\|},\quad"
            r" b_{1d} = \frac{b_{3d}\times v_d}{\|b_{3d}\times v_d\|},\quad"
            r" b_{2d} = b_{3d}\times b_{1d}\\"
            r" R_d &= \begin{bmatrix}b_{1d} & b_{2d} & b_{3d}\end{bmatrix}\end{aligned}"),
    "7.9": ("x row of the translational model, z down (ERRATA 1)",
            r"\ddot{x} = -\frac{u_t}{m}\,r_{13}"),
    "7.10": ("y row of the translational model, z down (ERRATA 1)",
             r"\ddot{y} = -\frac{u_t}{m}\,r_{23}"),
    "7.11": ("z row of the translational model, z down (ERRATA 1)",
             r"\ddot{z} = g - \frac{u_t}{m}\,r_{33}"),
    "7.12": ("height function f_z of the path-following loop",
             r"f_z : \mathbb{R} \to \mathbb{R},\quad f_z(z) = z - z_0"),
    "7.13": ("second derivative of f_z, z down (ERRATA 12)",
             r"\ddot{f}_z = \frac{\partial^2 f_z}{\partial z^2}\,\dot{z}^2"
             r" + \frac{\partial f_z}{\partial z}\Big(g - \frac{r_{33}}{m}\,u_t\Big)"),
    "7.14": ("thrust of the height loop (ERRATA 12)",
             r"u_t = \frac{m}{r_{33}}\left(g - \frac{u_z - \frac{\partial^2 f_z}"
             r"{\partial z^2}\,\dot{z}^2}{\partial f_z/\partial z}\right)"
             r" = \frac{m}{r_{33}}\,(g - u_z)\ \text{ for } f_z = z - z_0"),
    "7.15": ("height chain, first row",
             r"\dot{\xi}_1^z = \xi_2^z,\quad \xi_1^z = f_z,\ \xi_2^z = \dot{f}_z"),
    "7.16": ("height chain, input row and its law",
             r"\dot{\xi}_2^z = u_z = -k_{z1}\,\xi_1^z - k_{z2}\,\xi_2^z"),
    "7.17": ("x-y path functions alpha_1, alpha_2 (circle case)",
             r"\alpha_1(x, y) = \frac{(x - c_x)^2 + (y - c_y)^2 - r^2}{2r},\quad"
             r" \alpha_2(x, y) = r\,\operatorname{atan2}(y - c_y,\ x - c_x)"),
    "7.18": ("x-y stage in control-affine form, z down (ERRATA 1)",
             r"\begin{aligned}\dot{\bar{x}} &= f(\bar{x}) + g_1(\bar{x})\,r_{13}"
             r" + g_2(\bar{x})\,r_{23},\quad \bar{x} = (x, y, v_x, v_y)\\"
             r" f &= (v_x, v_y, 0, 0),\quad g_1 = (0, 0, -\tfrac{u_t}{m}, 0),\quad"
             r" g_2 = (0, 0, 0, -\tfrac{u_t}{m})\end{aligned}"),
    "7.19": ("decoupling matrix of the x-y stage",
             r"D(\bar{x}) = \begin{bmatrix}L_{g_1}L_f\alpha_1 & L_{g_2}L_f\alpha_1\\"
             r" L_{g_1}L_f\alpha_2 & L_{g_2}L_f\alpha_2\end{bmatrix} = -\frac{u_t}{m}"
             r"\begin{bmatrix}\partial_x\alpha_1 & \partial_y\alpha_1\\"
             r" \partial_x\alpha_2 & \partial_y\alpha_2\end{bmatrix}"),
    "7.20": ("determinant of the x-y decoupling matrix",
             r"\det D(\bar{x}) = \Big(\frac{u_t}{m}\Big)^2"
             r"\big\langle d_{xy}\alpha_1,\ (d_{xy}\alpha_2)_{-\pi/2}\big\rangle"
             r" = \Big(\frac{u_t}{m}\Big)^2\big(\partial_x\alpha_1\,\partial_y\alpha_2"
             r" - \partial_y\alpha_1\,\partial_x\alpha_2\big)"),
}
